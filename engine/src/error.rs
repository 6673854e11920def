//! The engine's one error type.
use ash::vk;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// (Not a `#[source]`: the message already holds the result, and a chain would print it twice.)
    #[error("Vulkan: {0}")]
    Vulkan(vk::Result),
    #[error("no Vulkan driver found ({0}); for software Vulkan install Mesa's lavapipe (Debian and Ubuntu: apt install mesa-vulkan-drivers), or a GPU's driver")]
    NoDriver(String),
    #[error("could not load the Vulkan loader (libvulkan.so.1): {0}")]
    Loader(String),
    #[error("no Vulkan device found")]
    NoDevice,
    #[error("no Vulkan device matches {wanted:?}; devices: {available}")]
    DeviceNotFound { wanted: String, available: String },
    #[error("device {device:?} lacks what the engine needs: {}", missing.join(", "))]
    MissingFeatures { device: String, missing: Vec<String> },
    #[error("the Khronos validation layer (VK_LAYER_KHRONOS_validation) is not installed; install vulkan-validationlayers")]
    NoValidationLayer,
    #[error("GPU memory: {0}")]
    Alloc(#[from] gpu_allocator::AllocationError),
    #[error("{what}: {size} is beyond the device's limit of {limit}")]
    Limit { what: String, size: u64, limit: u64 },
    #[error("{file}: {key}: {msg}")]
    Input { file: String, key: String, msg: String },
    #[error("{file}: {msg}")]
    File { file: String, msg: String },
    #[error("{tensor}: {count} non-finite values (NaN or infinite) at step {step}; they were not applied")]
    NonFinite { tensor: String, count: u64, step: u32 },
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn input(file: impl Into<String>, key: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Input { file: file.into(), key: key.into(), msg: msg.into() }
    }
    pub fn file(file: impl Into<String>, msg: impl std::fmt::Display) -> Self {
        Error::File { file: file.into(), msg: msg.to_string() }
    }
}

impl From<vk::Result> for Error {
    fn from(r: vk::Result) -> Self {
        Error::Vulkan(r)
    }
}
