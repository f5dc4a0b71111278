//! The terminal UI loop of `bench monitor`: raw mode and the alternate screen (crossterm),
//! draws ~10 times a second, `q`, `Esc` or Ctrl-C quit.
//!
//! The terminal is restored on every way out: a normal quit and an error (a guard's
//! `Drop`), a panic (a panic hook restores it before the message is printed), SIGINT and
//! SIGTERM (handlers set a flag the loop reads; raw mode delivers Ctrl-C as a key).
//!
//! Between draws the loop drains the subscribers every [`POLL`]; while no run is on the
//! instance it asks iceoryx2 whether one started every [`WAIT_POLL`].

use std::io::{stdout, Stdout};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use crossterm::execute;
use crossterm::terminal::{
    disable_raw_mode, enable_raw_mode, EnterAlternateScreen, LeaveAlternateScreen,
};
use ratatui::backend::CrosstermBackend;
use ratatui::Terminal;

use super::attach::{Monitor, MonitorError};
use super::model::Model;
use super::view::{draw, Link};

/// Time between two draws.
pub const REFRESH: Duration = Duration::from_millis(100);
/// Time between two drains of the subscribers.
pub const POLL: Duration = Duration::from_millis(20);
/// Time between two looks for a run while none is attached.
pub const WAIT_POLL: Duration = Duration::from_millis(250);

fn restore() {
    let _ = disable_raw_mode();
    let _ = execute!(stdout(), LeaveAlternateScreen, crossterm::cursor::Show);
}

/// Restores the terminal when dropped.
struct Guard;

impl Drop for Guard {
    fn drop(&mut self) {
        restore();
    }
}

fn setup() -> Result<(Guard, Terminal<CrosstermBackend<Stdout>>), MonitorError> {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore();
        previous(info);
    }));
    enable_raw_mode()?;
    let guard = Guard;
    execute!(stdout(), EnterAlternateScreen, crossterm::cursor::Hide)?;
    let terminal = Terminal::new(CrosstermBackend::new(stdout()))?;
    Ok((guard, terminal))
}

/// Whether a key quits.
fn quits(ev: &Event) -> bool {
    match ev {
        Event::Key(k) if k.kind != KeyEventKind::Release => {
            matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                || (k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL))
        }
        _ => false,
    }
}

/// Runs the UI until a quit key or a signal.
pub fn run(monitor: &mut Monitor, model: &mut Model) -> Result<(), MonitorError> {
    let stop = crate::recorder::logger::install_signal_handlers();
    let (_guard, mut terminal) = setup()?;
    let mut last_draw: Option<Instant> = None;
    let mut last_look: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) {
        let due = monitor.attached() || last_look.is_none_or(|t| t.elapsed() >= WAIT_POLL);
        if due {
            last_look = Some(Instant::now());
            monitor.poll(model)?;
        }
        if last_draw.is_none_or(|t| t.elapsed() >= REFRESH) {
            last_draw = Some(Instant::now());
            let link = if monitor.attached() {
                Link::Attached
            } else {
                Link::Waiting
            };
            let snap = model.snapshot();
            let trail: Vec<[f64; 2]> = model.trail().collect();
            terminal.draw(|f| draw(f, &snap, &trail, link))?;
        }
        if event::poll(POLL)? && quits(&event::read()?) {
            break;
        }
    }
    Ok(())
}
