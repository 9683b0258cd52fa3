//! Logging through the importer's fmi2CallbackLogger, under the declared categories.

use super::types::{Fmi2CallbackFunctions, Fmi2Status};
use fmi2::LOG_CATEGORIES;
use std::ffi::CString;

/// Index of a category in [`LOG_CATEGORIES`].
#[derive(Clone, Copy, Debug)]
pub enum Category {
    Events = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
}

impl Category {
    pub fn for_status(status: Fmi2Status) -> Self {
        match status {
            Fmi2Status::Warning => Category::Warning,
            Fmi2Status::Discard => Category::Discard,
            Fmi2Status::Error => Category::Error,
            Fmi2Status::Fatal => Category::Fatal,
            _ => Category::Events,
        }
    }
}

pub struct Logger {
    callbacks: Fmi2CallbackFunctions,
    instance_name: CString,
    /// Per category: logged (errors are logged whatever this says).
    enabled: [bool; LOG_CATEGORIES.len()],
    /// fmi2Instantiate's loggingOn, which fmi2Reset brings back.
    logging_on: bool,
}

impl Logger {
    pub fn new(callbacks: Fmi2CallbackFunctions, instance_name: &str, logging_on: bool) -> Self {
        Self {
            callbacks,
            instance_name: to_cstring(instance_name),
            enabled: [logging_on; LOG_CATEGORIES.len()],
            logging_on,
        }
    }

    /// Back to the switches fmi2Instantiate set (fmi2Reset: "the same state as if
    /// fmi2Instantiate would have been called").
    pub fn restore(&mut self) {
        self.enabled = [self.logging_on; LOG_CATEGORIES.len()];
    }

    /// fmi2SetDebugLogging: with no categories, logging of every category goes on or
    /// off; with categories, those go on (loggingOn true) or off (false), the rest stay.
    pub fn set_debug_logging(&mut self, logging_on: bool, categories: &[String]) -> Result<(), String> {
        let mut chosen = [false; LOG_CATEGORIES.len()];
        for c in categories {
            match LOG_CATEGORIES.iter().position(|(name, _)| name == c) {
                Some(i) => chosen[i] = true,
                None => return Err(format!("unknown log category '{c}'")),
            }
        }
        let all = LOG_CATEGORIES.len() - 1;
        if categories.is_empty() || chosen[all] {
            chosen = [true; LOG_CATEGORIES.len()];
        }
        for (e, c) in self.enabled.iter_mut().zip(chosen) {
            if c {
                *e = logging_on;
            }
        }
        Ok(())
    }

    /// Errors are always reported, whatever the debug-logging switch says: an
    /// importer that gets fmi2Error should be able to tell why.
    pub fn log(&self, status: Fmi2Status, category: Category, message: &str) {
        let always = matches!(status, Fmi2Status::Error | Fmi2Status::Fatal);
        if !(always || self.enabled[category as usize]) {
            return;
        }
        emit(&self.callbacks, &self.instance_name, status, category, message);
    }

    pub fn error(&self, message: &str) {
        self.log(Fmi2Status::Error, Category::Error, message);
    }

    pub fn event(&self, message: &str) {
        self.log(Fmi2Status::Ok, Category::Events, message);
    }
}

fn to_cstring(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

/// One call of the importer's logger. The message is a printf format in C, so a '%'
/// in our text is doubled; the category is never NULL.
pub fn emit(callbacks: &Fmi2CallbackFunctions, instance: &CString, status: Fmi2Status, category: Category, message: &str) {
    let Some(logger) = callbacks.logger else { return };
    let category = to_cstring(LOG_CATEGORIES[category as usize].0);
    let message = to_cstring(&message.replace('%', "%%"));
    // SAFETY: the importer gave us this function for exactly these arguments.
    unsafe {
        logger(callbacks.component_environment, instance.as_ptr(), status, category.as_ptr(), message.as_ptr());
    }
}
