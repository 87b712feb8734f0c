# syntax=docker/dockerfile:1
# One image for every role of roam: the single `orchestrator` binary plays the
# learner, the inference server and the actors (`orchestrator learner|inference|actor`)
# as well as `up`. Build from the repository root:
#   docker build -f deploy/Dockerfile -t roam:dev .

# ---- builder: the whole workspace, release build of the orchestrator only ----
# The toolchain the project is built and tested with (rustc 1.95; MSRV 1.90).
FROM rust:1.95-bookworm AS builder
WORKDIR /src
COPY . .
# Cache the registry and target folder between builds (BuildKit); copy the binary out
# of the cache mount so the next stage can see it.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked -p roam-orchestrator \
 && cp target/release/orchestrator /usr/local/bin/orchestrator

# ---- runtime: slim Debian, the binary, an unprivileged user ----
FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /var/lib/roam --create-home roam
COPY --from=builder /usr/local/bin/orchestrator /usr/local/bin/orchestrator
USER 10001
WORKDIR /var/lib/roam
# gRPC (learner 50051, inference 50052) and the metrics endpoint.
EXPOSE 50051 50052 9464
ENTRYPOINT ["/usr/local/bin/orchestrator"]
CMD ["--help"]
