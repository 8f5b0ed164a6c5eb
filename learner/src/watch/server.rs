//! The page's HTTP side (axum on one thread): the page itself and three read-only JSON answers —
//! `/api/state` (actors, learner, processes), `/api/maps?actor=K` (the self-model's maps of that
//! actor's state) and `/api/curves` (the run's curves). With an access token every `/api/` request
//! must carry `Authorization: Bearer TOKEN`; one without gets 401 and nothing else.

use std::path::PathBuf;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};

use axum::Router;
use axum::extract::{Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Json, Response};
use axum::routing::get;
use base64::Engine as _;
use protocol::{Config, SHAPE_NAMES};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::curves::Curves;
use super::feed::{Board, MapRequest};
use crate::launch::processes;

const PAGE: &str = include_str!("page.html");

/// What every request may read.
pub struct App {
    pub config: Config,
    pub run_dir: PathBuf,
    pub token: Option<String>,
    pub board: Arc<Mutex<Board>>,
    pub maps: Mutex<Sender<MapRequest>>,
    pub curves: Mutex<Curves>,
    /// The `Host` values this page answers to without a token (its own address and the loopback
    /// names, with its port), set once it listens.
    pub hosts: std::sync::OnceLock<Vec<String>>,
}

/// The `Host` values a page on `address:port` answers to: a page on loopback must not answer a
/// page of another site that a browser resolves to 127.0.0.1 (DNS rebinding), which would read the
/// run without any token.
pub fn own_hosts(address: &str, port: u16) -> Vec<String> {
    let mut names = vec!["127.0.0.1".to_string(), "localhost".to_string(), "[::1]".to_string()];
    names.push(if address.contains(':') { format!("[{address}]") } else { address.to_string() });
    names.into_iter().map(|n| format!("{n}:{port}")).collect()
}

pub fn router(app: Arc<App>) -> Router {
    let api = Router::new()
        .route("/api/state", get(state))
        .route("/api/maps", get(maps))
        .route("/api/curves", get(curves))
        .route_layer(middleware::from_fn_with_state(app.clone(), authorise));
    Router::new().route("/", get(page)).merge(api).layer(middleware::from_fn_with_state(app.clone(), own_host)).with_state(app)
}

async fn own_host(State(app): State<Arc<App>>, request: Request, next: Next) -> Response {
    let host = request.headers().get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or_default();
    let known = app.hosts.get().is_some_and(|hosts| hosts.iter().any(|h| h.eq_ignore_ascii_case(host)));
    // With a token the token is the check (the page may be reached under any name then).
    if app.token.is_some() || known {
        next.run(request).await
    } else {
        (StatusCode::MISDIRECTED_REQUEST, "this page answers to its own address only\n").into_response()
    }
}

/// Compare without an early exit, so the time taken says nothing about how much of a guess matched.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Whether a request may read the run: no token is set, or it carries the token.
pub fn authorised(token: Option<&str>, headers: &HeaderMap) -> bool {
    let Some(token) = token else { return true };
    let given = headers.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).and_then(|v| v.strip_prefix("Bearer "));
    given.is_some_and(|g| same(g.as_bytes(), token.as_bytes()))
}

async fn authorise(State(app): State<Arc<App>>, request: Request, next: Next) -> Response {
    if authorised(app.token.as_deref(), request.headers()) {
        next.run(request).await
    } else {
        (StatusCode::UNAUTHORIZED, [(header::WWW_AUTHENTICATE, "Bearer")]).into_response()
    }
}

async fn page() -> impl IntoResponse {
    ([(header::CACHE_CONTROL, "no-store")], Html(PAGE))
}

fn finite(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}

async fn state(State(app): State<Arc<App>>) -> Json<Value> {
    let c = &app.config;
    let status: Value = std::fs::read(app.run_dir.join(crate::run_dir::STATUS_JSON))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or(Value::Null);
    let board = app.board.lock().expect("board lock");
    let b64 = base64::engine::general_purpose::STANDARD;
    let actors: Vec<Value> = board
        .actors
        .iter()
        .map(|(id, v)| {
            let (h, t) = (&v.preview.header, &v.preview.truth);
            let objects: Vec<Value> = t.objects[..(t.n_objects as usize).min(t.objects.len())]
                .iter()
                .map(|o| {
                    json!({
                        "shape": SHAPE_NAMES.get(o.shape_id as usize).copied().unwrap_or("?"),
                        "x": o.position[0], "z": o.position[2], "in_view": o.in_view == 1, "actionable": o.actionable == 1,
                    })
                })
                .collect();
            json!({
                "id": id, "step": h.step, "scene": h.scene_id, "policy_version": h.policy_version,
                "incarnation": format!("{:016x}", h.incarnation), "incarnations": v.incarnations,
                "age_s": v.received.elapsed().as_secs_f32(), "sigma": finite(h.sigma_chosen),
                "play": t.is_play_state(), "n_in_view": t.n_in_view, "n_actionable": t.n_actionable,
                "x": t.agent_position[0], "z": t.agent_position[1], "yaw": t.agent_yaw, "objects": objects,
                "trail": v.trail.iter().collect::<Vec<_>>(),
                "frame": b64.encode(v.preview.frame()),
            })
        })
        .collect();
    Json(json!({
        "run": {
            "profile": c.profile, "variant": c.model.variant.name(), "run_dir": app.run_dir.display().to_string(),
            "actors": c.training.actors, "room_size": c.playroom.room_size, "delta": c.playroom.delta,
            "agent_radius": c.playroom.agent_radius, "image": [c.playroom.image_height, c.playroom.image_width],
            "n_objects": c.playroom.n_objects, "horizon": c.policy.horizon, "max_updates": c.training.max_updates,
        },
        "learner": status,
        "processes": processes::read(&app.run_dir),
        "previews": {"received": board.received, "refused": board.refused},
        "actors": actors,
    }))
}

#[derive(Debug, Deserialize)]
struct MapsQuery {
    actor: u32,
}

async fn maps(State(app): State<Arc<App>>, Query(q): Query<MapsQuery>) -> Response {
    let (reply, answer) = tokio::sync::oneshot::channel();
    if app.maps.lock().expect("maps lock").send(MapRequest { actor: q.actor, reply }).is_err() {
        return (StatusCode::SERVICE_UNAVAILABLE, Json(json!({"error": "the page's feed has stopped"}))).into_response();
    }
    match answer.await {
        Ok(Ok(maps)) => Json(maps).into_response(),
        Ok(Err(e)) => (StatusCode::NOT_FOUND, Json(json!({"error": e}))).into_response(),
        Err(_) => (StatusCode::SERVICE_UNAVAILABLE, Json(json!({"error": "the page's feed has stopped"}))).into_response(),
    }
}

#[derive(Debug, Serialize)]
struct CurvesError {
    error: String,
}

async fn curves(State(app): State<Arc<App>>) -> Response {
    let mut curves = app.curves.lock().expect("curves lock");
    match curves.refresh() {
        Ok(()) => Json(curves.reply()).into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, Json(CurvesError { error: format!("reading {}: {e}", crate::run_dir::METRICS_CSV) }))
            .into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_exact_token_is_let_in() {
        let with = |v: &str| {
            let mut h = HeaderMap::new();
            h.insert(header::AUTHORIZATION, v.parse().unwrap());
            h
        };
        assert!(authorised(None, &HeaderMap::new()), "no token set: loopback, open");
        assert!(authorised(Some("s3cret"), &with("Bearer s3cret")));
        for wrong in ["Bearer s3cre", "Bearer s3cret!", "bearer s3cret", "s3cret", "Bearer "] {
            assert!(!authorised(Some("s3cret"), &with(wrong)), "{wrong}");
        }
        assert!(!authorised(Some("s3cret"), &HeaderMap::new()));
    }

    #[test]
    fn a_page_answers_to_its_own_names_with_its_port() {
        let hosts = own_hosts("127.0.0.1", 8787);
        assert!(hosts.contains(&"localhost:8787".to_string()) && hosts.contains(&"[::1]:8787".to_string()));
        assert!(!hosts.iter().any(|h| h.starts_with("evil.example")));
        assert!(own_hosts("::1", 9).contains(&"[::1]:9".to_string()));
    }
}
