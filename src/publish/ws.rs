//! `GET /api/v1/stream`: a snapshot of the vessels on connect, then `fix`,
//! `track`, `nofix` and `expired` messages as they happen.
//!
//! Each client has one task that owns its [`Outbox`]: it takes messages from the
//! fan-out, filters them by the client's subscription, and coalesces them per
//! vessel while the client's socket is busy, so a slow client never stalls the
//! engine or another client. What a client missed is announced with a `missed`
//! marker; a client lagging behind the fan-out gets a fresh snapshot; a client that
//! accepts nothing for `ws_max_stall`, or lets too many vessels pile up, is
//! disconnected. A second task only writes to the socket.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::response::{IntoResponse, Response};
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::mpsc;
use tokio::time::Instant;

use super::dto::Views;
use super::error::ApiError;
use super::outbox::{Next, Outbox, Pushed};
use super::subscription::Filter;
use super::{AppState, EventKind};
use crate::model::EmitterId;

/// WebSocket close code for a client dropped for being too slow (1008, policy).
const CLOSE_TOO_SLOW: u16 = 1008;
/// WebSocket close code on shutdown (1001, going away).
const CLOSE_GOING_AWAY: u16 = 1001;
/// Read buffer of a client connection, bytes.
const CLIENT_READ_BUFFER_BYTES: usize = 4096;

#[derive(Debug, Default, Deserialize)]
pub struct StreamQuery {
    pub emitters: Option<String>,
    pub bbox: Option<String>,
}

pub async fn stream(
    ws: WebSocketUpgrade,
    Query(q): Query<StreamQuery>,
    State(state): State<AppState>,
) -> Response {
    let filter = match Filter::from_query(q.emitters.as_deref(), q.bbox.as_deref()) {
        Ok(f) => f,
        Err(e) => return ApiError::BadRequest(e.to_string()).into_response(),
    };
    let Ok(permit) = state.ws_slots.clone().try_acquire_owned() else {
        state
            .metrics
            .ws_disconnects
            .with_label_values(&["refused"])
            .inc();
        return ApiError::Unavailable("too many stream clients").into_response();
    };
    // Clients send only small control messages; a small read buffer matters
    // because the WebSocket layer zero-fills it on every read attempt.
    ws.read_buffer_size(CLIENT_READ_BUFFER_BYTES)
        .on_upgrade(move |socket| async move {
            state.metrics.ws_clients.inc();
            let end = client(socket, filter, &state).await;
            state.metrics.ws_clients.dec();
            state.metrics.ws_disconnects.with_label_values(&[end]).inc();
            tracing::debug!(end, "stream client left");
            drop(permit);
        })
}

type Key = (EventKind, EmitterId);

/// Serves one client until it leaves, is dropped, or the daemon stops; returns
/// why it ended (a metric label).
async fn client(socket: WebSocket, mut filter: Filter, state: &AppState) -> &'static str {
    let server = &state.views.config().server;
    // Subscribe before taking the snapshot, so nothing falls between them.
    let mut events = state.events.subscribe();
    let (mut sink, mut incoming) = socket.split();
    let (to_writer, mut writer_rx) = mpsc::channel::<Message>(server.ws_send_queue_messages);
    // When the writer's current socket write began (ns after `base`, plus one),
    // or zero when it is idle: a write that does not finish is a client that
    // does not read, even when nothing else is pending for it.
    let base = std::time::Instant::now();
    let busy_since = Arc::new(AtomicU64::new(0));
    let busy = busy_since.clone();
    let writer = tokio::spawn(async move {
        let mark = |on: bool| {
            let v = if on {
                u64::try_from(base.elapsed().as_nanos()).unwrap_or(u64::MAX - 1) + 1
            } else {
                0
            };
            busy.store(v, Ordering::Relaxed);
        };
        while let Some(msg) = writer_rx.recv().await {
            let closing = matches!(msg, Message::Close(_));
            mark(true);
            // Feed without flushing while more is queued: one flush per burst.
            if sink.feed(msg).await.is_err() {
                return;
            }
            if (writer_rx.is_empty() || closing) && sink.flush().await.is_err() {
                return;
            }
            mark(false);
            if closing {
                return;
            }
        }
        let _ = sink.close().await;
    });
    let mut outbox: Outbox<Key, Utf8Bytes> = Outbox::new(server.ws_max_pending_messages);
    queue_snapshot(&mut outbox, state, &filter);
    let dropped = &state.metrics.ws_dropped_messages;
    let mut stall_check =
        tokio::time::interval((server.ws_max_stall / 4).max(std::time::Duration::from_millis(1)));
    let end = loop {
        tokio::select! {
            biased;
            () = state.shutdown.cancelled() => {
                close(&to_writer, CLOSE_GOING_AWAY, "daemon shutting down");
                break "shutdown";
            }
            received = events.recv() => match received {
                Ok(event) => {
                    let wanted = match event.kind {
                        // A tombstone has no position; a box subscriber gets it
                        // too, since it may have shown the vessel.
                        EventKind::Expired => filter.matches_emitter(event.emitter.as_str()),
                        _ => filter.matches(event.emitter.as_str(), event.position_deg),
                    };
                    if !wanted {
                        continue;
                    }
                    let key = (event.kind, event.emitter.clone());
                    match outbox.push(key, event.json.clone(), Instant::now().into_std()) {
                        Pushed::Queued => {}
                        Pushed::Coalesced => dropped.with_label_values(&["coalesced"]).inc(),
                        Pushed::Full => {
                            dropped
                                .with_label_values(&["disconnected"])
                                .inc_by(outbox.len() as u64);
                            close(&to_writer, CLOSE_TOO_SLOW, "too far behind");
                            break "too_slow";
                        }
                    }
                }
                Err(RecvError::Lagged(n)) => {
                    // The fan-out moved on without this client: what it lost is
                    // unknown, so it is told how much and given a fresh snapshot.
                    dropped.with_label_values(&["lagged"]).inc_by(n);
                    let now = Instant::now().into_std();
                    outbox.clear_superseded();
                    outbox.lagged(n, now);
                    queue_snapshot(&mut outbox, state, &filter);
                }
                Err(RecvError::Closed) => {
                    close(&to_writer, CLOSE_GOING_AWAY, "daemon shutting down");
                    break "shutdown";
                }
            },
            permit = to_writer.reserve(), if !outbox.is_empty() => {
                let Ok(permit) = permit else { break "error" };
                match outbox.pop(Instant::now().into_std()) {
                    Some(Next::Message(text)) => permit.send(Message::Text(text)),
                    Some(Next::Missed { count, reason }) => permit.send(Message::Text(
                        Views::missed_message(count, reason.as_str()).into(),
                    )),
                    None => continue,
                }
                state.metrics.ws_messages_sent.inc();
            }
            message = incoming.next() => match message {
                None | Some(Ok(Message::Close(_))) => break "client_closed",
                Some(Err(_)) => break "error",
                Some(Ok(Message::Text(text))) => match Filter::from_message(text.as_str()) {
                    Ok(new_filter) => {
                        filter = new_filter;
                        queue_snapshot(&mut outbox, state, &filter);
                    }
                    Err(e) => {
                        let reply = Views::error_message(&e.to_string());
                        if to_writer.try_send(Message::Text(reply.into())).is_err() {
                            tracing::debug!("stream client's queue full; error reply dropped");
                        }
                    }
                },
                // Pings are answered by the WebSocket layer; binary is ignored.
                Some(Ok(_)) => {}
            },
            _ = stall_check.tick() => {
                let writing_since = busy_since.load(Ordering::Relaxed);
                let write_stuck = writing_since != 0
                    && base.elapsed().as_nanos().saturating_sub(u128::from(writing_since - 1))
                        >= server.ws_max_stall.as_nanos();
                if write_stuck || outbox.is_stalled(Instant::now().into_std(), server.ws_max_stall) {
                    dropped
                        .with_label_values(&["disconnected"])
                        .inc_by(outbox.len() as u64);
                    close(&to_writer, CLOSE_TOO_SLOW, "not reading");
                    break "too_slow";
                }
            }
        }
    };
    drop(to_writer);
    // The writer ends once it has sent what it was given (or its socket failed);
    // a client that does not read cannot hold it past the stall bound: it is then
    // aborted, which drops the connection.
    let mut writer = writer;
    if tokio::time::timeout(server.ws_max_stall, &mut writer)
        .await
        .is_err()
    {
        writer.abort();
        tracing::debug!("stream writer stuck on a client that does not read; aborted");
    }
    end
}

fn queue_snapshot(outbox: &mut Outbox<Key, Utf8Bytes>, state: &AppState, filter: &Filter) {
    let snap = state.snapshots.latest();
    let text = state
        .views
        .snapshot_message(&snap, filter, state.clock.now_ns());
    let key = (EventKind::Snapshot, EmitterId::new("*"));
    // A snapshot supersedes an older queued one; it never overflows the outbox
    // because it shares one key.
    let _ = outbox.push(key, text.into(), Instant::now().into_std());
}

fn close(to_writer: &mpsc::Sender<Message>, code: u16, reason: &'static str) {
    let frame = CloseFrame {
        code,
        reason: Utf8Bytes::from_static(reason),
    };
    // When the writer's queue is full the client is not reading, so a close frame
    // could not reach it either; the connection is then just dropped.
    let _ = to_writer.try_send(Message::Close(Some(frame)));
}
