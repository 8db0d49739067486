//! Paper-style tables of several reports.

use crate::report::EvalReport;

pub fn markdown_table(_rows: &[(String, EvalReport)]) -> String {
    String::new()
}

pub fn csv_table(_rows: &[(String, EvalReport)]) -> String {
    String::new()
}
