//! Compiles the protocol with protox (pure Rust: no protoc needed) and tonic-prost-build.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=coevo/v1/coordinator.proto");
    let fds = protox::compile(["coevo/v1/coordinator.proto"], ["."])?;
    tonic_prost_build::configure()
        // A leased job's bytes are shared with the coordinator's queue (one copy of each
        // job's JSON and brain rows however many leases and answers hold it), not copied per
        // lease.
        .bytes(".coevo.v1.LeasedJob")
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
