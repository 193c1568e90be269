//! The shipped Foxglove layout (`foxglove/softctl.json`) fits the logs: every panel of
//! the mosaic has a config, every plotted path names a topic and a field the runs
//! write, and each robot's tab has a 3D panel on the scene topic.

use softctl_cli::engine::Topic;
use softctl_cli::robots::{carr, grub, king_louie};

fn layout() -> serde_json::Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../foxglove/softctl.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("the layout is shipped"))
        .expect("the layout is JSON")
}

/// Panel ids of a mosaic tree, with the panels of its tabs.
fn leaves(node: &serde_json::Value, panels: &serde_json::Value, out: &mut Vec<String>) {
    match node {
        serde_json::Value::String(id) => {
            out.push(id.clone());
            for tab in panels[id]["tabs"].as_array().into_iter().flatten() {
                leaves(&tab["layout"], panels, out);
            }
        }
        _ => {
            leaves(&node["first"], panels, out);
            leaves(&node["second"], panels, out);
        }
    }
}

#[test]
fn every_panel_is_configured_and_every_plotted_field_is_logged() {
    let layout = layout();
    let panels = &layout["configById"];
    let mut ids = Vec::new();
    leaves(&layout["layout"], panels, &mut ids);
    let mut sorted = ids.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), ids.len(), "a panel appears twice");
    let configured: Vec<&String> = panels.as_object().unwrap().keys().collect();
    assert_eq!(configured.len(), ids.len());
    for id in &ids {
        assert!(panels.get(id).is_some(), "{id} has no config");
    }
    let topics: Vec<Topic> = [grub::topics(), king_louie::topics(), carr::topics()].concat();
    let mut plotted = 0;
    for (id, config) in panels.as_object().unwrap() {
        for path in config["paths"].as_array().into_iter().flatten() {
            let value = path["value"].as_str().unwrap();
            let (topic, field) = value.split_once('.').unwrap();
            let t = topics
                .iter()
                .find(|t| t.name == topic)
                .unwrap_or_else(|| panic!("{id}: no topic {topic}"));
            assert!(
                t.fields.iter().any(|(f, _)| f == field),
                "{id}: {topic} has no field {field}"
            );
            plotted += 1;
        }
    }
    assert!(plotted >= 20, "{plotted}");
    // One tab per robot, each with a 3D panel drawing the scene.
    let tabs = panels["Tab!robots"]["tabs"].as_array().unwrap();
    assert_eq!(tabs.len(), 3);
    for robot in ["grub", "king_louie", "carr"] {
        let three_d = &panels[format!("3D!{robot}")];
        assert_eq!(three_d["topics"]["/scene"]["visible"], true, "{robot}");
        assert_eq!(three_d["followTf"], "world", "{robot}");
    }
}
