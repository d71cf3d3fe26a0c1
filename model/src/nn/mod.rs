//! The network, as the paper's Figure 2 and Table 4 name it: the embedding MLPs and PointNet of
//! layers A–C ([`embedding_mlp`], [`pointnet`]), the Transformer layer ([`transformer_layer`]),
//! factorized time/agent self-attention ([`factorized_attention`]), cross-attention to the road
//! graph ([`cross_attention`]), the padding-aware batch norm ([`batch_norm`]), the [`encoder`] and
//! [`decoder`] halves, the whole [`scene_transformer`], the joint and marginal [`loss`]es, and the
//! analytic forward FLOPs ([`flops`]). Everything takes `[batch, agents, time, d]` tensors.
//!
//! Ours, not the paper's: the decoder's anchored outputs ([`decoder::Decoder::anchor_trajectories`],
//! `ModelConfig::anchored_outputs`) and the widening of a trained model to twice its width with
//! the same function ([`widen`], Net2WiderNet), and what layer T may read of the anchors — its own
//! and the others' seen from it ([`anchor_inputs`]); with the `autodiff` feature, the attention
//! softmax's forward and gradient written out on flex (`attention_softmax`).

pub mod anchor_inputs;
#[cfg(feature = "autodiff")]
pub mod attention_softmax;
pub mod batch_norm;
pub mod cross_attention;
pub mod decoder;
pub mod embedding_mlp;
pub mod encoder;
pub mod factorized_attention;
pub mod flops;
pub mod loss;
pub mod pointnet;
pub mod scene_transformer;
pub mod transformer_layer;
pub mod widen;
