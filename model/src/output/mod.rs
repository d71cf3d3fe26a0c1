//! Tensors → results on the host: the futures of the evaluated agents ([`forecast`]), the
//! metrics as Waymo computes them ([`metrics`]), the inter-prediction overlap ([`overlap`]) and
//! the constant-velocity baseline every figure is reported beside ([`baseline`]) and road
//! compliance ([`offroad`]).

pub mod baseline;
pub mod forecast;
pub mod metrics;
pub mod offroad;
pub mod overlap;
