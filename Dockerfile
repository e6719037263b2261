# syntax=docker/dockerfile:1
# beamfix container image: a release build in the Rust image, then a slim
# Debian runtime with only the binary, running as an unprivileged user.
#
#   docker build -t beamfix .
#   docker run --rm -p 8080:8080 -p 9100:9100 -p 4700:4700/udp -p 4701:4701 \
#       -v "$PWD/config/beamfix.toml:/etc/beamfix/beamfix.toml:ro" beamfix
#   docker run --rm -p 8080:8080 beamfix demo     # the demo; open http://127.0.0.1:8080/
#
# The config is read from /etc/beamfix/beamfix.toml (mount your own; the image
# carries config/beamfix.toml there). BEAMFIX_SECTION__KEY variables override
# any key; the listen addresses are set below to all interfaces.

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
# The x86-64-v3 build flags (docs/build.md); for an older CPU, pass
# --build-arg BEAMFIX_RUSTFLAGS="-C target-cpu=x86-64", which replaces them.
COPY .cargo ./.cargo
ARG BEAMFIX_RUSTFLAGS=
COPY src ./src
COPY assets ./assets
COPY config ./config
COPY benches ./benches
COPY examples ./examples
# BuildKit caches keep the registry and the target directory between builds.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    ${BEAMFIX_RUSTFLAGS:+env RUSTFLAGS="$BEAMFIX_RUSTFLAGS"} cargo build --release --locked --bin beamfix \
    && install -D -m 0755 target/release/beamfix /out/beamfix

FROM debian:bookworm-slim AS runtime
RUN groupadd --system --gid 10001 beamfix \
    && useradd --system --uid 10001 --gid beamfix --no-create-home --home-dir /nonexistent \
       --shell /usr/sbin/nologin beamfix
COPY --from=build /out/beamfix /usr/local/bin/beamfix
COPY config/beamfix.toml /etc/beamfix/beamfix.toml
ENV BEAMFIX_SERVER__UDP_ADDR=0.0.0.0:4700 \
    BEAMFIX_SERVER__TCP_ADDR=0.0.0.0:4701 \
    BEAMFIX_SERVER__HTTP_ADDR=0.0.0.0:8080 \
    BEAMFIX_SERVER__METRICS_ADDR=0.0.0.0:9100 \
    BEAMFIX_LOG=info
USER 10001:10001
EXPOSE 4700/udp 4701/tcp 8080/tcp 9100/tcp
# Liveness from inside the container without an HTTP client in the image:
# bash's /dev/tcp sends GET /healthz to the API port and expects a 200.
HEALTHCHECK --interval=15s --timeout=3s --start-period=5s --retries=3 \
    CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\nHost: localhost\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
ENTRYPOINT ["/usr/local/bin/beamfix", "--log-json"]
CMD ["serve", "--config", "/etc/beamfix/beamfix.toml"]
