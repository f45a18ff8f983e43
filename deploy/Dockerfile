# coevo: the coordinator (`coevo`) and the worker (`coevo-worker`) in one image.
#
#   docker build -f deploy/Dockerfile -t coevo .
#
# The runtime base can be changed (for example to a locally imported Debian root file
# system) with --build-arg BASE=...
ARG BASE=debian:bookworm-slim

FROM rust:1-bookworm AS builder
WORKDIR /src
COPY . .
# Baseline x86-64 (no target-cpu): results are bit-identical on every x86-64 machine.
RUN cargo build --release --locked --bin coevo --bin coevo-worker

FROM ${BASE}
RUN useradd --system --uid 10001 --create-home --home-dir /data coevo
COPY --from=builder /src/target/release/coevo /src/target/release/coevo-worker /usr/local/bin/
USER 10001
WORKDIR /data
# 50051: the coordinator's gRPC port; 50052: the worker's gRPC health service.
EXPOSE 50051 50052
# A worker serves its health service on 50052 however it is started (`docker run coevo:latest
# --coordinator ...` and no other flag), so the health check below is right for it.
ENV COEVO_HEALTH_LISTEN=0.0.0.0:50052
HEALTHCHECK --interval=10s --timeout=3s --retries=3 \
  CMD ["coevo-worker", "--check-health", "127.0.0.1:50052"]
ENTRYPOINT ["coevo-worker"]
