#[allow(dead_code)] // until the `report` subcommand calls `report::write_report`
mod report;

fn main() {}
