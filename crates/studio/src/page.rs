//! The page: one HTML file with its style and script inline (no network beyond the server), and the starting
//! scenario as JSON inside it.

use armctl_control::ControlLaw;
use armctl_scenario::{Scenario, Setup};
use serde_json::json;

const HTML: &str = include_str!("../assets/studio.html");
const STYLE: &str = include_str!("../assets/studio.css");
const SCRIPT: &str = include_str!("../assets/studio.js");

/// The page for `initial` (already built into `setup`).
pub(crate) fn html(initial: &Scenario, setup: &Setup) -> String {
    let laws: Vec<_> = ControlLaw::ALL
        .iter()
        .map(|l| json!({"name": l.name(), "formula": l.formula()}))
        .collect();
    let info = setup.info();
    let init = json!({
        "scenario": initial,
        "dof": setup.dof(),
        "planar2": setup.planar2().is_some(),
        "robot": info.robot,
        "units": info.joint_units,
        // The report's line colours, one per joint (at least as many as the largest compiled joint count).
        "colors": (0..setup.dof().max(armctl_scenario::MAX_JOINTS))
            .map(armctl_report::plots::series_hex)
            .collect::<Vec<_>>(),
        "laws": laws,
        "version": env!("CARGO_PKG_VERSION"),
    });
    // `</` inside a script element would end it.
    let data = init.to_string().replace("</", "<\\/");
    // The data last, so that nothing in a scenario's text is taken for a placeholder.
    HTML.replace("/*STYLE*/", STYLE)
        .replace("/*SCRIPT*/", SCRIPT)
        .replace("/*DATA*/", &data)
}
