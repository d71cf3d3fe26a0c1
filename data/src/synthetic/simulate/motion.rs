//! Moving the agents: integrating their accelerations along their routes, and their poses at the
//! recorded steps.

use super::{Pose, SIM_DT, World};
use crate::synthetic::idm;

impl World<'_> {
    /// Pose of agent `i` now.
    fn pose(&self, i: usize) -> Pose {
        let a = &self.agents[i];
        let c = self.map.net.route_point(a.route, a.s);
        let (mut d, mut dd) = (a.side_offset, 0.0);
        if let Some(lc) = a.lc {
            let (o, od) = lc.offset(a.s);
            d += o;
            dd += od;
        }
        let n = c.t.left();
        let p = c.p + n * d;
        let dir = c.t * (1.0 - c.kappa * d) + n * dd;
        let vel = dir * a.v;
        Pose { x: p.x, y: p.y, heading: dir.angle(), vx: vel.x, vy: vel.y }
    }

    pub(super) fn record(&mut self, k: usize) {
        for i in 0..self.agents.len() {
            if !self.agents[i].alive {
                continue;
            }
            let pose = self.pose(i);
            let t = &mut self.tracks[i];
            if t.is_empty() {
                t.resize(self.cfg.steps, None);
            }
            t[k] = Some(pose);
        }
    }

    pub(super) fn integrate(&mut self) {
        let net = &self.map.net;
        // An agent on an imposed path is moved by `follow_path`.
        let imposed = self.path_agent();
        for (_, a) in self.agents.iter_mut().enumerate().filter(|(i, a)| a.alive && Some(*i) != imposed) {
            let (acc, v, ds) = idm::actuate(a.v, a.a, a.a_cmd, SIM_DT);
            a.a = acc;
            a.v = v;
            a.s += ds;
            a.lc_cooldown = (a.lc_cooldown - SIM_DT).max(0.0);
            if let Some(lc) = a.lc
                && lc.done(a.s)
            {
                a.lc = None;
            }
            let plan = &net.routes[a.route];
            if !plan.spec.dead_end && a.s - 0.5 * a.body.length > plan.len {
                a.alive = false;
            }
        }
    }
}
