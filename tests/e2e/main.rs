//! The daemon end to end, over real loopback sockets: one test binary, one
//! `spawn_app()` per test.

mod helpers;

mod access;
mod bad_input;
mod dashboard;
mod hostile;
mod realtime;
mod recording;
mod rest;
mod shutdown;
mod tls;
mod traffic;
mod websocket;
