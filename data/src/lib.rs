//! Where scenes come from, natively: the deterministic synthetic generator ([`synthetic`]) and the
//! importers of real datasets ([`import`]: WOMD, Argoverse 2, INTERACTION, ETH/UCY). Everything
//! produces [`scene::Scene`]s.

pub mod import;
pub mod synthetic;
