//! Does burn's distributed data parallel path run on this build's CPU devices? Starts burn's
//! collective communication server for two autodiff CPU devices and all-reduces one tensor
//! across them, as burn-train's DDP strategy does with every gradient, and prints what happened:
//! the sum on success, burn's own panic message otherwise.
//!
//! `cargo run -p training --example ddp_probe` (burn-flex, the training crate's backend). With
//! burn 0.22 it prints "does not run: Distributed operations are not supported for device
//! Flex(Cpu)": burn's collectives are implemented for CUDA (and its remote backend) only.

use burn::tensor::distributed::{DistributedConfig, DistributedContext, ReduceOperation, all_reduce};
use burn::tensor::{Device, Tensor};

fn main() {
    let devices = vec![Device::flex().autodiff(), Device::flex().autodiff()];
    println!("burn's DDP on two flex devices: {devices:?}");
    // burn's panic is the answer here, printed below once instead of with a backtrace.
    std::panic::set_hook(Box::new(|_| {}));
    let outcome = std::panic::catch_unwind(|| {
        let _context =
            DistributedContext::init(devices.clone(), DistributedConfig { all_reduce_op: ReduceOperation::Sum });
        let x = Tensor::<1>::from_floats([1.0, 2.0, 3.0], &devices[0]);
        all_reduce(x, ReduceOperation::Sum, devices.clone()).resolve().into_data()
    });
    match outcome {
        Ok(sum) => println!("ran: all-reduce gave {sum:?}"),
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic without a message".into());
            println!("does not run: {message}");
            std::process::exit(1);
        }
    }
}
