//! Shared by every crate that links tch (their Cargo.toml says `build = "../shared/model/build.rs"`).
//! Give the binaries (and test binaries) of the crate an rpath to libtorch, so they run without
//! LD_LIBRARY_PATH. torch-sys only prints the library directory to direct dependents
//! (`links = "tch"`), which is why every crate linking tch names torch-sys itself.
fn main() {
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
    // Keep libtorch.so (and through it libtorch_cuda.so) in NEEDED even though no symbol of ours
    // names it directly; without it CUDA silently disappears on GPU machines.
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    println!("cargo:rustc-link-arg=-ltorch");
    println!("cargo:rerun-if-env-changed=LIBTORCH");
}
