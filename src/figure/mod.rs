//! Figures: log-log charts ([`chart`]) with text drawn in an embedded font ([`text`]), for
//! `motes accuracy`, `motes bench --particles` and the captions of contact sheets. Every
//! figure has a title naming its scene, axis labels with units, a legend and a footer with the
//! adapter and the date; [`chart::Layout`] says where each went.

pub mod chart;
pub mod text;

pub use chart::{
    civil_from_days, decade_label, footer, today, Chart, ChartLayout, Figure, Layout, Series,
    PALETTE,
};
pub use text::{draw_text, draw_text_up, line_height, text_width, Align, Canvas, Rect};
