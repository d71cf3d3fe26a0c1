//! What is stored and shipped: the weights container ([`weights`]), the model card beside it
//! ([`model_card`]), the server's model listing as the app reads it ([`listing`]), and the
//! evaluation reports `eval --report` writes for browsing without re-running ([`report`]).

pub mod listing;
pub mod model_card;
pub mod report;
pub mod weights;
