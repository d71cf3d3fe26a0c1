//! What is stored and shipped: the weights container ([`weights`]), the model card beside it
//! ([`model_card`]), and the server's model listing as the app reads it ([`listing`]).

pub mod listing;
pub mod model_card;
pub mod weights;
