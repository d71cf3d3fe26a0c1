//! The native backends `train`, `eval` and `bench` run on. burn-flex is the default: measured
//! fastest of those the default build carries (README, "Benchmark"). burn-ndarray is built in too;
//! with the `openblas` feature its matrix products are OpenBLAS's. burn-tch (libtorch) only with
//! the `tch` feature, which links the libtorch of an installed PyTorch (`LIBTORCH_USE_PYTORCH=1`).

use burn::tensor::Device;
use clap::ValueEnum;
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// burn-flex (burn 0.22's recommended CPU backend), the default.
    Flex,
    /// burn-ndarray (deprecated in burn 0.22 in favour of flex); OpenBLAS matmuls with the
    /// `openblas` build feature.
    Ndarray,
    /// burn-tch on libtorch's CPU kernels (build feature `tch`).
    #[cfg(feature = "tch")]
    Tch,
}

impl Backend {
    pub fn device(self) -> Device {
        match self {
            Backend::Flex => Device::flex(),
            #[allow(deprecated)]
            Backend::Ndarray => Device::ndarray(),
            // burn 0.22 deprecates burn-tch; it is here to be measured against.
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            Backend::Tch => Device::libtorch(),
        }
    }

    /// The name on the command line.
    pub fn name(self) -> String {
        self.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default()
    }
}
