#!/usr/bin/env bash
# Builds the coevo image (`coevo:latest`: coordinator and worker) on a machine without a
# container registry: the binaries are built on the host with cargo, the runtime base is a
# Debian minbase root file system made with debootstrap and loaded with `docker import`
# (cached in target/coevo-base/ and as the image coevo-base:bookworm).
#
#   deploy/build-images.sh                  # release binaries
#   COEVO_PROFILE=debug deploy/build-images.sh   # the debug build (CI adds COEVO_PREBUILT=1:
#                                                # the binaries cargo test just built)
#
# The host must run the same Debian release as the base (bookworm), or older, so that the
# binaries find the C library they were linked against. With a registry, deploy/Dockerfile
# builds everything inside containers instead.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PROFILE=${COEVO_PROFILE:-release}
IMAGE=${COEVO_IMAGE:-coevo:latest}
SUITE=${COEVO_SUITE:-bookworm}
BASE=coevo-base:$SUITE
MIRROR=${COEVO_MIRROR:-http://deb.debian.org/debian}
CACHE=$ROOT/target/coevo-base
CONTEXT=$ROOT/target/coevo-image

start=$(date +%s)
echo "== binaries ($PROFILE)"
case "$PROFILE" in
  release) (cd "$ROOT" && cargo build --release --locked --bin coevo --bin coevo-worker); bin=$ROOT/target/release ;;
  debug)
    bin=$ROOT/target/debug
    # COEVO_PREBUILT=1 (what .ci/run sets): the binaries `cargo test --workspace` just built and
    # tested are the ones imaged (a plain `cargo build` resolves other features and would
    # compile them again, a few minutes on 2 cores).
    if [ "${COEVO_PREBUILT:-}" = 1 ] && [ -x "$bin/coevo" ] && [ -x "$bin/coevo-worker" ]; then
      echo "   using the binaries the tests built ($bin)"
    else
      (cd "$ROOT" && cargo build --locked --bin coevo --bin coevo-worker)
    fi ;;
  *) echo "COEVO_PROFILE must be release or debug, not $PROFILE" >&2; exit 2 ;;
esac

echo "== base image $BASE"
if docker image inspect "$BASE" >/dev/null 2>&1; then
  echo "present"
else
  mkdir -p "$CACHE"
  tarball=$CACHE/$SUITE-minbase.tar
  if [ ! -s "$tarball" ]; then
    if ! command -v debootstrap >/dev/null; then
      echo "installing debootstrap (Debian package)"
      if [ "$(id -u)" = 0 ]; then apt-get install -y -q debootstrap >/dev/null
      else sudo apt-get install -y -q debootstrap >/dev/null; fi
    fi
    rootfs=$CACHE/rootfs
    rm -rf "$rootfs"
    echo "debootstrap --variant=minbase $SUITE ($MIRROR)"
    debootstrap --variant=minbase "$SUITE" "$rootfs" "$MIRROR" >"$CACHE/debootstrap.log" 2>&1 \
      || { tail -20 "$CACHE/debootstrap.log" >&2; exit 1; }
    # Package caches and lists are not needed at run time.
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
    tar -C "$rootfs" -cf "$tarball.part" . && mv "$tarball.part" "$tarball"
    rm -rf "$rootfs"
  fi
  docker import "$tarball" "$BASE" >/dev/null
  echo "imported $tarball"
fi

echo "== image $IMAGE"
rm -rf "$CONTEXT" && mkdir -p "$CONTEXT"
cp "$bin/coevo" "$bin/coevo-worker" "$ROOT/deploy/Dockerfile.runtime" "$CONTEXT/"
# Debug information is for the host's debugger, not for the image.
if command -v strip >/dev/null; then strip --strip-debug "$CONTEXT/coevo" "$CONTEXT/coevo-worker"; fi
docker build -q -t "$IMAGE" --build-arg BASE="$BASE" -f "$CONTEXT/Dockerfile.runtime" "$CONTEXT" >/dev/null
docker run --rm --entrypoint coevo "$IMAGE" --version >/dev/null
echo "built $IMAGE in $(( $(date +%s) - start )) s ($(docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}'))"
