# The image the Kubernetes manifests run (ballast-synth:latest). From the repository root:
#
#   docker build -f deploy/Dockerfile -t ballast-synth:latest .
#
# Two stages: the toolchain stays in the first, the second holds the one binary, which links
# only glibc, libm and libgcc_s. The build fetches nothing but crates (Cargo.lock, --locked).
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p ballast-synth

FROM debian:bookworm-slim
COPY --from=build /src/target/release/ballast-synth /usr/local/bin/ballast-synth
ENTRYPOINT ["ballast-synth"]
