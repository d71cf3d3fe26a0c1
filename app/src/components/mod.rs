//! The app's components, one per file. [`App`] wires them up; the state and its intents are
//! [`crate::analysis::Analysis`] (shared by context), inference is scheduled by
//! [`crate::scheduler`]. The panels and the map only read signals and call intents.

mod agent_panel;
mod app;
mod compare_panel;
mod futures_panel;
mod help;
mod influence_panel;
mod legend;
mod link_messages;
mod map_view;
mod model_panel;
mod plots_panel;
mod report_panel;
mod rerun_panel;
mod scene_picker;
mod share_bar;
mod timeline;

pub use agent_panel::AgentPanel;
pub use app::App;
pub use compare_panel::ComparePanel;
pub use futures_panel::FuturesPanel;
pub use help::Help;
pub use influence_panel::InfluencePanel;
pub use legend::Legend;
pub use link_messages::LinkMessages;
pub use map_view::MapView;
pub use model_panel::ModelPanel;
pub use plots_panel::PlotsPanel;
pub use report_panel::ReportPanel;
pub use rerun_panel::RerunPanel;
pub use scene_picker::ScenePicker;
pub use share_bar::{ShareBar, link_with};
pub use timeline::Timeline;
