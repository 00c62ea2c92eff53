//! Execution providers (GPU and platform accelerators) for ONNX Runtime.
//!
//! They are compiled in only with cargo features (`cuda`, `coreml`,
//! `directml`), which forward to `ort`'s features of the same name; nothing
//! is downloaded either way (the provider libraries come with the ONNX
//! Runtime build the user installed, e.g. `pip install onnxruntime-gpu`).
//! Each is registered explicitly per session with `error_on_failure`, and
//! when registration fails the session is built on the CPU instead, so the
//! provider that really runs is known ([`super::session::Model::provider`]);
//! `ort` would otherwise fall back to the CPU silently. tract ignores them.

use ort::session::builder::SessionBuilder;

/// The providers this build asks for, in order of preference, as a label
/// (`CPU` when built without provider features).
#[must_use]
pub fn requested_label() -> String {
    let names = requested_names();
    if names.is_empty() {
        "CPU".into()
    } else {
        format!("{} with CPU fallback", names.join(", "))
    }
}

/// Names of the providers compiled in.
#[must_use]
pub fn requested_names() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut v: Vec<&'static str> = Vec::new();
    #[cfg(feature = "cuda")]
    v.push("CUDA");
    #[cfg(feature = "coreml")]
    v.push("CoreML");
    #[cfg(feature = "directml")]
    v.push("DirectML");
    v
}

/// Registers the compiled-in providers on `builder`, the first that works
/// wins; returns the builder and the provider that will run (`CPU` if none).
pub(crate) fn register(builder: SessionBuilder) -> (SessionBuilder, &'static str) {
    #[allow(unused_mut)]
    let mut builder = builder;
    #[cfg(feature = "cuda")]
    {
        match builder
            .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
        {
            Ok(b) => return (b, "CUDA"),
            Err(e) => builder = e.recover(),
        }
    }
    #[cfg(feature = "coreml")]
    {
        match builder
            .with_execution_providers([ort::ep::CoreML::default().build().error_on_failure()])
        {
            Ok(b) => return (b, "CoreML"),
            Err(e) => builder = e.recover(),
        }
    }
    #[cfg(feature = "directml")]
    {
        match builder
            .with_execution_providers([ort::ep::DirectML::default().build().error_on_failure()])
        {
            Ok(b) => return (b, "DirectML"),
            Err(e) => builder = e.recover(),
        }
    }
    (builder, "CPU")
}
