//! The Connection against a minimal JSON-RPC station on a real Unix socket: it retries with a
//! growing delay while there is no station, connects, names itself, subscribes, forwards
//! notifications and answers (refusals included), and notices when the station goes away.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use mochi_tui::app::StationMsg;
use mochi_tui::conn::{self, ConnState};
use mochi_tui::{Request, fake};
use serde_json::{Value, json};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixListener;
use tokio::sync::mpsc;

async fn next(rx: &mut mpsc::Receiver<StationMsg>) -> StationMsg {
    tokio::time::timeout(Duration::from_secs(5), rx.recv())
        .await
        .expect("a message in time")
        .expect("channel open")
}

/// Serve one client: answer the few methods the console uses, push one snapshot after the
/// subscription, then hang up when `hang_up` fires.
async fn fake_station(l: UnixListener, mut hang_up: mpsc::Receiver<()>) -> Vec<String> {
    let (s, _) = l.accept().await.unwrap();
    let (rd, mut wr) = s.into_split();
    let mut lines = BufReader::new(rd).lines();
    let mut seen = Vec::new();
    loop {
        tokio::select! {
            _ = hang_up.recv() => return seen,
            line = lines.next_line() => {
                let Ok(Some(line)) = line else { return seen };
                let req: Value = serde_json::from_str(&line).unwrap();
                let id = req["id"].clone();
                let method = req["method"].as_str().unwrap().to_string();
                seen.push(method.clone());
                let resp = match method.as_str() {
                    "client.hello" => json!({"jsonrpc":"2.0","id":id,"result":{"client": req["params"]["name"]}}),
                    "station.info" => json!({"jsonrpc":"2.0","id":id,"result":{"version":"0","proto_major":1,"epoch":1,"socket":"s","roster":2,"client":"console@t"}}),
                    "swarm.snapshot" => json!({"jsonrpc":"2.0","id":id,"result": fake::fake_snapshot(2, 0)}),
                    "swarm.subscribe" => json!({"jsonrpc":"2.0","id":id,"result":{"subscription":7}}),
                    "manual.take" => json!({"jsonrpc":"2.0","id":id,"error":{"code":-32002,"message":"blimp-01 is held in Manual by console@other","data":{"holder":"console@other"}}}),
                    _ => json!({"jsonrpc":"2.0","id":id,"error":{"code":-32601,"message":"method not found"}}),
                };
                let mut out = resp.to_string();
                out.push('\n');
                wr.write_all(out.as_bytes()).await.unwrap();
                if method == "swarm.subscribe" {
                    let n = json!({"jsonrpc":"2.0","method":"swarm.snapshot","params":{"subscription":7,"snapshot": fake::fake_snapshot(2, 50)}});
                    wr.write_all(format!("{n}\n").as_bytes()).await.unwrap();
                }
            }
        }
    }
}

#[tokio::test]
async fn connects_after_backoff_forwards_everything_and_notices_the_loss() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("station.sock");
    let (tx, mut rx) = mpsc::channel(64);
    let handle = conn::spawn(sock.clone(), "console@t".into(), tx);

    // No station yet: attempts with a doubling delay, each shown.
    assert_eq!(
        next(&mut rx).await,
        StationMsg::Conn(ConnState::Connecting { attempt: 1 })
    );
    match next(&mut rx).await {
        StationMsg::Conn(ConnState::Reconnecting {
            attempt: 1,
            retry_ms: 200,
            error,
        }) => {
            assert!(error.contains("cannot connect"), "{error}")
        }
        other => panic!("expected a retry, got {other:?}"),
    }
    // Requests while away are refused at once, not queued.
    handle.send(Request::LandAll);
    assert!(matches!(
        next(&mut rx).await,
        StationMsg::Reply {
            req: Request::LandAll,
            result: Err(_)
        }
    ));
    assert_eq!(
        next(&mut rx).await,
        StationMsg::Conn(ConnState::Connecting { attempt: 2 })
    );
    assert!(matches!(
        next(&mut rx).await,
        StationMsg::Conn(ConnState::Reconnecting {
            attempt: 2,
            retry_ms: 400,
            ..
        })
    ));

    let l = UnixListener::bind(&sock).unwrap();
    let (hang_tx, hang_rx) = mpsc::channel(1);
    let server = tokio::spawn(fake_station(l, hang_rx));
    assert_eq!(
        next(&mut rx).await,
        StationMsg::Conn(ConnState::Connecting { attempt: 3 })
    );
    assert!(matches!(next(&mut rx).await, StationMsg::Info(i) if i.client == "console@t"));
    assert!(
        matches!(next(&mut rx).await, StationMsg::Snapshot(s) if s.blimps.len() == 2 && s.t_ms == 0)
    );
    assert_eq!(next(&mut rx).await, StationMsg::Conn(ConnState::Connected));
    assert!(
        matches!(next(&mut rx).await, StationMsg::Snapshot(s) if s.t_ms == 50),
        "the subscription's notification"
    );

    // A refusal comes back with the holder's name.
    handle.send(Request::TakeManual {
        blimp: fake::fake_mac(0),
    });
    match next(&mut rx).await {
        StationMsg::Reply {
            req: Request::TakeManual { .. },
            result: Err(e),
        } => {
            assert_eq!(e.holder.as_deref(), Some("console@other"));
            assert_eq!(e.code, Some(mochi_api::codes::LEASE_HELD));
        }
        other => panic!("expected the refusal, got {other:?}"),
    }

    // The station goes away: the console says so and retries from the first delay.
    hang_tx.send(()).await.unwrap();
    let seen = server.await.unwrap();
    assert_eq!(
        &seen[..4],
        [
            "client.hello",
            "station.info",
            "swarm.snapshot",
            "swarm.subscribe"
        ]
    );
    assert!(matches!(
        next(&mut rx).await,
        StationMsg::Conn(ConnState::Reconnecting {
            attempt: 1,
            retry_ms: 200,
            ..
        })
    ));
}
