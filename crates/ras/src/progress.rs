//! The terminal side of progress: the engine and the libraries report through callbacks
//! (`ras_engine::exec::RunProgress`), and only the binary draws bars.

use indicatif::{ProgressBar, ProgressStyle};
use ras_engine::exec::RunProgress;

/// A run's node bar: position = tasks ended, length = tasks known so far, message = the task
/// computing now.
pub struct NodeBar(ProgressBar);

impl NodeBar {
    pub fn new() -> NodeBar {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} nodes {wide_msg}",
            )
            .expect("static template")
            .progress_chars("=> "),
        );
        NodeBar(bar)
    }
}

impl RunProgress for NodeBar {
    fn tasks_added(&self, n: u64) {
        self.0.inc_length(n);
    }

    fn task_started(&self, node: &str, object: Option<&str>) {
        self.0.set_message(match object {
            Some(o) => format!("{node} [{o}]"),
            None => node.to_string(),
        });
    }

    fn task_finished(&self) {
        self.0.inc(1);
    }

    fn finished(&self) {
        self.0.finish_and_clear();
    }
}
