//! Where scenes come from, natively: the deterministic synthetic generator ([`synthetic`]) and,
//! later, the importers of real datasets. Everything produces [`model::Scene`]s.

pub mod synthetic;
