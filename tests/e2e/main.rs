//! The daemon end to end, over real loopback sockets: one test binary, one
//! `spawn_app()` per test.

mod helpers;

mod bad_input;
mod dashboard;
mod recording;
mod rest;
mod shutdown;
mod traffic;
mod websocket;
