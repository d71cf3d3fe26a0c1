//! `scene-transformer eval --findings`: the paper's findings 1–5 on the same scenes, each with
//! its numbers and whether it reproduces (finding 6, factorized against flat attention, needs a
//! flat model trained at the same budget: `--flat-weights`).

use crate::eval::card_beside;
use burn::tensor::Device;
use model::nn::loss::LossFormulation;
use model::output::metrics::{MetricsReport, MissCriterion};
use model::{ModelConfig, SceneTransformer};
use serde::Serialize;
use std::path::Path;
use training::SceneSet;
use training::evaluate::{EvalOptions, EvalTask, evaluate_views};

#[derive(Serialize)]
pub struct Finding {
    pub number: usize,
    pub claim: &'static str,
    pub metric: String,
    /// The value the claim says should be lower (or, for "beats", the winner's).
    pub expected_lower: f64,
    pub other: f64,
    /// The claimed side is lower by at least 1 % of the larger value.
    pub reproduces: bool,
}

pub struct Loaded {
    pub config: ModelConfig,
    pub model: SceneTransformer,
    pub loss: LossFormulation,
}

impl Loaded {
    /// The same model without its learned position offsets ([`SceneTransformer::anchors_alone`]).
    pub fn anchors_alone(self) -> Loaded {
        Loaded { model: self.model.anchors_alone(), ..self }
    }
}

pub fn load(path: &Path, device: &Device) -> anyhow::Result<Loaded> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    let (config, model) =
        model::artifact::weights::from_bytes(&bytes, device).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let card = card_beside(path)?.ok_or_else(|| anyhow::anyhow!("no model card beside {}", path.display()))?;
    Ok(Loaded { config, model, loss: card.loss })
}

/// The model's tables under each of `tasks` (the motion-prediction views share a forward pass).
fn reports(
    m: &Loaded,
    set: &SceneSet,
    tasks: &[EvalTask],
    criterion: MissCriterion,
    device: &Device,
) -> anyhow::Result<Vec<MetricsReport>> {
    let options = EvalOptions { task: tasks[0], criterion, ..EvalOptions::default() };
    let all = evaluate_views(&m.model, &m.config, m.loss, set, &options, tasks, device)?;
    Ok(all.into_iter().map(|r| r.model).collect())
}

fn report(
    m: &Loaded,
    set: &SceneSet,
    task: EvalTask,
    criterion: MissCriterion,
    device: &Device,
) -> anyhow::Result<MetricsReport> {
    Ok(reports(m, set, &[task], criterion, device)?.remove(0))
}

fn last_horizon(r: &MetricsReport) -> String {
    r.joint.last().map(|row| row.horizon.clone()).unwrap_or_default()
}

/// Findings 1–6 (6 only with a flat model).
pub fn findings(
    joint: &Loaded,
    marginal: &Loaded,
    flat: Option<&Loaded>,
    set: &SceneSet,
    criterion: MissCriterion,
    device: &Device,
) -> anyhow::Result<Vec<Finding>> {
    let tasks = [EvalTask::Mp, EvalTask::GcpAv, EvalTask::MpAv, EvalTask::CmpOthers, EvalTask::MpOthers];
    let [j, gcp, mp_av, cmp, mp_others]: [MetricsReport; 5] = reports(joint, set, &tasks, criterion, device)?
        .try_into()
        .map_err(|_| anyhow::anyhow!("one report per task"))?;
    let m = report(marginal, set, EvalTask::Mp, criterion, device)?;
    let h = last_horizon(&j);
    let jr = j.joint_row(&h).ok_or_else(|| anyhow::anyhow!("no joint row at {h}"))?;
    let mr = m.joint_row(&h).ok_or_else(|| anyhow::anyhow!("no joint row at {h}"))?;
    let jm = j.marginal_row(&h, "all").ok_or_else(|| anyhow::anyhow!("no marginal row at {h}"))?;
    let mm = m.marginal_row(&h, "all").ok_or_else(|| anyhow::anyhow!("no marginal row at {h}"))?;
    let mut out = Vec::new();
    let mut push = |number, claim, metric: String, lower: Option<f64>, other: Option<f64>| {
        if let (Some(a), Some(b)) = (lower, other) {
            // A difference under 1 % of the larger value is not counted as a reproduction.
            let reproduces = a < b && (b - a) >= 0.01 * a.abs().max(b.abs());
            out.push(Finding { number, claim, metric, expected_lower: a, other: b, reproduces });
        }
    };
    let claim1 = "joint beats marginal-as-joint";
    push(1, claim1, format!("minSADE@{h}"), jr.min_sade, mr.min_sade);
    push(1, claim1, format!("minSFDE@{h}"), jr.min_sfde, mr.min_sfde);
    push(1, claim1, format!("SMR@{h}"), jr.smr, mr.smr);
    // The same on the interacting pair (as WOMD's interactive metrics), where the scenes name one.
    if let (Some(jp), Some(mp)) = (j.joint_pair_row(&h), m.joint_pair_row(&h)) {
        push(1, claim1, format!("minSADE@{h} pair"), jp.min_sade, mp.min_sade);
        push(1, claim1, format!("minSFDE@{h} pair"), jp.min_sfde, mp.min_sfde);
        push(1, claim1, format!("SMR@{h} pair"), jp.smr, mp.smr);
    }
    let claim2 = "marginal beats joint-as-marginal";
    push(2, claim2, format!("minADE@{h}"), mm.min_ade, jm.min_ade);
    push(2, claim2, format!("minFDE@{h}"), mm.min_fde, jm.min_fde);
    push(2, claim2, format!("MR@{h}"), mm.miss_rate, jm.miss_rate);
    push(3, "joint overlaps less than marginal", "overlapRate".into(), j.overlap.rate, m.overlap.rate);
    let minade = |r: &MetricsReport| r.marginal_row(&h, "all").and_then(|row| row.min_ade);
    push(4, "GCP lowers the AV's minADE (joint model)", format!("minADE@{h} AV"), minade(&gcp), minade(&mp_av));
    push(
        5,
        "CMP lowers the other agents' minADE (joint model)",
        format!("minADE@{h} others"),
        minade(&cmp),
        minade(&mp_others),
    );
    if let Some(flat) = flat {
        let f = report(flat, set, EvalTask::Mp, criterion, device)?;
        let same_loss = |r: &MetricsReport| match flat.loss {
            LossFormulation::Joint => r.joint_row(&h).and_then(|row| row.min_sade),
            LossFormulation::Marginal => r.marginal_row(&h, "all").and_then(|row| row.min_ade),
        };
        let factorized = if flat.loss == LossFormulation::Joint { &j } else { &m };
        push(
            6,
            "factorized beats flat attention",
            format!("{}@{h}", if flat.loss == LossFormulation::Joint { "minSADE" } else { "minADE" }),
            same_loss(factorized),
            same_loss(&f),
        );
    }
    Ok(out)
}

pub fn print(findings: &[Finding]) {
    println!("| # | claim | metric | expected lower | other | difference | reproduces (≥ 1 %) |");
    println!("|---|---|---|---|---|---|---|");
    for f in findings {
        println!(
            "| {} | {} | {} | {:.3} | {:.3} | {:+.2} % | {} |",
            f.number,
            f.claim,
            f.metric,
            f.expected_lower,
            f.other,
            if f.other != 0.0 { 100.0 * (f.expected_lower - f.other) / f.other.abs() } else { 0.0 },
            if f.reproduces { "yes" } else { "no" }
        );
    }
}
