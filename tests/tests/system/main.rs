//! The whole system as real processes: coordinators and workers on loopback, the protocol
//! spoken by a raw client, the SLURM scripts, MuJoCo loading the exported models, a replay page
//! in headless Chromium, and the deployment files against the binaries. One test binary, so that libtest runs all of them on
//! every core at once instead of one binary after another: each module is one part.

mod browser;
mod cluster;
mod deploy;
mod distributed;
mod mujoco;
mod protocol;
mod slurm;
