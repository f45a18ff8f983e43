//! Compiles the protocol with protox (pure Rust: no protoc needed) and tonic-prost-build.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=coevo/v1/coordinator.proto");
    let fds = protox::compile(["coevo/v1/coordinator.proto"], ["."])?;
    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
