//! The workbench's integration tests, one binary: the tilt estimator and
//! its shipped networks against freshly generated grids, the sweep's golden
//! counts, and ViSP's golden cases read through the inspect report.

mod estimator;
mod sweep_golden;
mod visp_golden;
