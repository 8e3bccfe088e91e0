//! The operator at the keyboard (the paper's experiments, Sect. 8: "the human operator must
//! press a key to launch the action at each iteration"): `t` tap, `m` push-maximum,
//! `a` push-average, `l` push-learned, `s` stop; one key per line, the current `e_k` shown.

use std::io::{BufRead, Write};

use crate::error::{ControllerError, Result};
use crate::policy::select::Choice;
use sandservo_scenes::PushStrategy;

/// What the operator is shown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorPrompt {
    /// The iteration, 1-based.
    pub k: u32,
    /// `e_k`.
    pub error: f64,
    /// Whether `l` (push-learned) is available.
    pub learned_available: bool,
}

/// Someone (or something) choosing the action type at each iteration.
pub trait Operator {
    /// The choice for this prompt.
    fn choose(&mut self, prompt: &OperatorPrompt) -> Result<Choice>;
}

/// The key's choice: the first non-blank character of `line`, case-insensitive (`t`, `m`,
/// `a`, `l`, `s`); `None` for anything else.
pub fn parse_key(line: &str) -> Option<Choice> {
    match line.trim_start().chars().next()?.to_ascii_lowercase() {
        't' => Some(Choice::Tap),
        'm' => Some(Choice::Push(PushStrategy::Max)),
        'a' => Some(Choice::Push(PushStrategy::Average)),
        'l' => Some(Choice::Push(PushStrategy::Learned)),
        's' => Some(Choice::Stop),
        _ => None,
    }
}

/// An operator at a terminal: writes the prompt to `output`, reads one line from `input`.
/// Unknown keys (and `l` without a model) re-prompt; the end of the input means stop.
#[derive(Debug)]
pub struct TerminalOperator<R, W> {
    input: R,
    output: W,
}

impl<R: BufRead, W: Write> TerminalOperator<R, W> {
    /// An operator reading `input` and prompting on `output`.
    pub fn new(input: R, output: W) -> Self {
        Self { input, output }
    }

    /// Gives back the input and output (tests read what was prompted).
    pub fn into_parts(self) -> (R, W) {
        (self.input, self.output)
    }
}

impl TerminalOperator<std::io::StdinLock<'static>, std::io::Stderr> {
    /// The process's terminal: keys from stdin, prompts on stderr (stdout stays for output).
    pub fn stdio() -> Self {
        Self::new(std::io::stdin().lock(), std::io::stderr())
    }
}

fn io_error(what: &str, e: &std::io::Error) -> ControllerError {
    ControllerError::Io {
        path: what.into(),
        message: e.to_string(),
    }
}

impl<R: BufRead, W: Write> Operator for TerminalOperator<R, W> {
    fn choose(&mut self, prompt: &OperatorPrompt) -> Result<Choice> {
        let learned = if prompt.learned_available {
            ", [l] push-learned"
        } else {
            ""
        };
        loop {
            write!(
                self.output,
                "k = {}, e_k = {:.4}: [t] tap, [m] push-max, [a] push-average{learned}, \
                 [s] stop > ",
                prompt.k, prompt.error
            )
            .and_then(|()| self.output.flush())
            .map_err(|e| io_error("operator prompt", &e))?;
            let mut line = String::new();
            let n = self
                .input
                .read_line(&mut line)
                .map_err(|e| io_error("operator input", &e))?;
            if n == 0 {
                let _ = writeln!(self.output, "(end of input: stop)");
                return Ok(Choice::Stop);
            }
            match parse_key(&line) {
                Some(Choice::Push(PushStrategy::Learned)) if !prompt.learned_available => {
                    let _ = writeln!(self.output, "no learned model is loaded");
                }
                Some(choice) => return Ok(choice),
                None => {
                    let _ = writeln!(self.output, "unknown key {:?}", line.trim());
                }
            }
        }
    }
}
