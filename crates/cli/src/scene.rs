//! What Foxglove's 3D panel draws of a run: `foxglove.SceneUpdate` messages on
//! `/scene`. The robots' bodies are entities locked to the frames of `/tf` (published
//! once, they move with the frames); the payload appears and disappears with its
//! events; the CARR's muscles are lines redrawn each tick.

use serde_json::{json, Value};

/// The topic of the scene.
pub const SCENE_TOPIC: &str = "/scene";

/// Draws the scene from a tick's time and state row: a `foxglove.SceneUpdate` message
/// when something changed, else `None`.
pub type SceneFn = Box<dyn FnMut(f64, &[f64]) -> Option<String> + Send>;

/// A Foxglove time stamp `{sec, nsec}` of simulated time `t`, the log time of its
/// message.
pub fn time(t: f64) -> Value {
    let ns = crate::log::log_time_ns(t);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A pose: position (m) and orientation `[x, y, z, w]`.
pub fn pose(position: [f64; 3], orientation: [f64; 4]) -> Value {
    json!({
        "position": { "x": position[0], "y": position[1], "z": position[2] },
        "orientation": { "x": orientation[0], "y": orientation[1], "z": orientation[2], "w": orientation[3] }
    })
}

/// An RGBA colour, components 0–1.
pub fn color(rgba: [f64; 4]) -> Value {
    json!({ "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] })
}

/// Orientation that turns a primitive's local z axis onto x (a cylinder along a link).
pub const Z_TO_X: [f64; 4] = [
    0.0,
    core::f64::consts::FRAC_1_SQRT_2,
    0.0,
    core::f64::consts::FRAC_1_SQRT_2,
];
/// No rotation.
pub const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

/// An entity `id` in `frame`, locked to it (it moves with the frame's transforms), with
/// the given primitives (`{"cylinders": [...]}` and so on).
pub fn entity(t: f64, frame: &str, id: &str, primitives: Value) -> Value {
    let mut e = json!({
        "timestamp": time(t),
        "frame_id": frame,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": true,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": []
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), primitives.as_object()) {
        for (k, v) in p {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

/// A cylinder of `diameter` and `length` at `pose`.
pub fn cylinder(pose: Value, diameter: f64, length: f64, rgba: [f64; 4]) -> Value {
    json!({
        "pose": pose,
        "size": { "x": diameter, "y": diameter, "z": length },
        "bottom_scale": 1.0, "top_scale": 1.0,
        "color": color(rgba)
    })
}

/// A sphere of `diameter` at `pose`.
pub fn sphere(pose: Value, diameter: f64, rgba: [f64; 4]) -> Value {
    json!({ "pose": pose, "size": { "x": diameter, "y": diameter, "z": diameter }, "color": color(rgba) })
}

/// A box of `size` (m) at `pose`.
pub fn cube(pose: Value, size: [f64; 3], rgba: [f64; 4]) -> Value {
    json!({ "pose": pose, "size": { "x": size[0], "y": size[1], "z": size[2] }, "color": color(rgba) })
}

/// Separate segments between consecutive pairs of `points` (m), `thickness` in m.
pub fn line_list(points: &[[f64; 3]], thickness: f64, rgba: [f64; 4]) -> Value {
    let pts: Vec<Value> = points
        .iter()
        .map(|p| json!({ "x": p[0], "y": p[1], "z": p[2] }))
        .collect();
    json!({
        "type": 2,
        "pose": pose([0.0; 3], IDENTITY),
        "thickness": thickness,
        "scale_invariant": false,
        "points": pts,
        "color": color(rgba),
        "colors": [],
        "indices": []
    })
}

/// A `foxglove.SceneUpdate` at `t` adding or replacing `entities` and deleting the
/// entities `deleted` (by id).
pub fn update(t: f64, entities: Vec<Value>, deleted: &[&str]) -> String {
    let deletions: Vec<Value> = deleted
        .iter()
        .map(|id| json!({ "timestamp": time(t), "type": 0, "id": id }))
        .collect();
    json!({ "deletions": deletions, "entities": entities }).to_string()
}

/// `foxglove.SceneUpdate` in JSON Schema (the fields softctl writes).
pub fn schema() -> Value {
    json!({
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": { "type": "array", "items": { "type": "object" } },
            "entities": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "timestamp": { "type": "object" },
                        "frame_id": { "type": "string" },
                        "id": { "type": "string" },
                        "lifetime": { "type": "object" },
                        "frame_locked": { "type": "boolean" },
                        "metadata": { "type": "array" },
                        "arrows": { "type": "array" },
                        "cubes": { "type": "array" },
                        "spheres": { "type": "array" },
                        "cylinders": { "type": "array" },
                        "lines": { "type": "array" },
                        "triangles": { "type": "array" },
                        "texts": { "type": "array" },
                        "models": { "type": "array" }
                    }
                }
            }
        }
    })
}

/// Colours of the drawings.
pub mod colors {
    /// Inflated fabric links.
    pub const LINK: [f64; 4] = [0.85, 0.85, 0.80, 1.0];
    /// A payload.
    pub const PAYLOAD: [f64; 4] = [0.90, 0.35, 0.10, 1.0];
    /// The CARR footplate.
    pub const PLATE: [f64; 4] = [0.60, 0.65, 0.70, 1.0];
    /// Pneumatic muscles.
    pub const MUSCLE: [f64; 4] = [0.15, 0.35, 0.85, 1.0];
}

/// A scene with a payload sphere in `payload_frame` that appears, is replaced and
/// disappears as the state row's last value (the payload, kg) changes, plus the
/// robot's `bodies` published at the first tick.
pub fn with_payload(bodies: Vec<(String, String, Value)>, payload_frame: &'static str) -> SceneFn {
    let mut last: Option<f64> = None;
    Box::new(move |t: f64, state: &[f64]| {
        let payload = state.last().copied().unwrap_or(0.0);
        if last == Some(payload) {
            return None;
        }
        let mut entities = Vec::new();
        if last.is_none() {
            for (frame, id, primitives) in &bodies {
                entities.push(entity(t, frame, id, primitives.clone()));
            }
        }
        let mut deleted = Vec::new();
        if payload > 0.0 {
            // A steel-ish sphere whose size shows the mass: 7800 kg/m³.
            let d = 2.0 * (3.0 * payload / (4.0 * core::f64::consts::PI * 7800.0)).cbrt();
            entities.push(entity(
                t,
                payload_frame,
                "payload",
                json!({ "spheres": [sphere(pose([0.0; 3], IDENTITY), d, colors::PAYLOAD)] }),
            ));
        } else if last.is_some_and(|p| p > 0.0) {
            deleted.push("payload");
        }
        last = Some(payload);
        Some(update(t, entities, &deleted))
    })
}
