//! The one place that maps a backend name to a Burn `Device`.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Burn backends sef can run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// Burn's pure-Rust CPU backend (the default).
    Flex,
    /// The ndarray CPU backend (deprecated by Burn, kept for users who ask for it).
    Ndarray,
    /// wgpu (Vulkan, Metal, DX12); needs the `wgpu` cargo feature.
    Wgpu,
    /// NVIDIA CUDA; needs the `cuda` cargo feature.
    Cuda,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Flex => "flex",
            Backend::Ndarray => "ndarray",
            Backend::Wgpu => "wgpu",
            Backend::Cuda => "cuda",
        }
    }

    /// Backends compiled into this binary.
    pub fn compiled() -> Vec<Backend> {
        let mut v = vec![Backend::Flex, Backend::Ndarray];
        if cfg!(feature = "wgpu") {
            v.push(Backend::Wgpu);
        }
        if cfg!(feature = "cuda") {
            v.push(Backend::Cuda);
        }
        v
    }

    /// The autodiff device for training on this backend.
    pub fn device(self) -> Result<Device> {
        let missing = |feature: &str| {
            Error::invalid(
                "backend",
                format!(
                    "{} is not compiled into this binary; rebuild with `cargo build --release --features {feature}`",
                    self.name()
                ),
            )
        };
        let device = match self {
            Backend::Flex => Device::flex(),
            #[allow(deprecated)]
            Backend::Ndarray => Device::ndarray(),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
            #[cfg(not(feature = "wgpu"))]
            Backend::Wgpu => return Err(missing("wgpu")),
            #[cfg(feature = "cuda")]
            Backend::Cuda => Device::cuda(0),
            #[cfg(not(feature = "cuda"))]
            Backend::Cuda => return Err(missing("cuda")),
        };
        Ok(device.autodiff())
    }
}

/// Whether tensors on `device` live in host memory (the CPU backends), where one loop over
/// their elements beats a chain of tensor ops.
pub fn is_host(device: &Device) -> bool {
    #[allow(deprecated)]
    let ndarray = Device::ndarray();
    *device == Device::flex() || *device == ndarray
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
