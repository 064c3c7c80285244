//! A node's checkpoint: its protocol value, written atomically to the file
//! its `checkpoint` parameter names whenever it changed in a way a restart
//! must not lose, and read back when the node starts again with the same
//! arguments, so that the node goes on with the episode where it was.
//!
//! The file is JSON: the node program, its start parameters (a checkpoint
//! written with others is refused, not mixed in) and the protocol value.
//! A write goes to a temporary file beside it and is renamed over it, so
//! that a node killed at any moment leaves the last complete checkpoint.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context as _};
use ros2_client::log::LogLevel;
use ros2_client::ParameterValue;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::runtime::{ParamSpec, RosNode};

/// The `checkpoint` parameter every node has.
pub fn param() -> ParamSpec {
    ParamSpec::new(
        "checkpoint",
        ParameterValue::String(String::new()),
        "file where the node keeps what a restart needs to resume the episode (empty: none); \
         perpetua launch gives each node one",
    )
}

#[derive(Serialize, Deserialize)]
struct File<T> {
    node: String,
    parameters: BTreeMap<String, String>,
    state: T,
}

/// Where a node keeps its checkpoint, and what it was started with.
pub struct Checkpoint {
    path: PathBuf,
    temporary: PathBuf,
    node: String,
    parameters: BTreeMap<String, String>,
    written: Option<u64>,
    failed: bool,
}

impl Checkpoint {
    /// The node's checkpoint, if its `checkpoint` parameter names one, and
    /// the state it holds, if the file exists: `Err` when the file cannot
    /// be read or was written by another node or with other parameters.
    pub fn open<T: DeserializeOwned>(ros: &RosNode, node: &str) -> anyhow::Result<Option<(Self, Option<T>)>> {
        let path = ros.string("checkpoint");
        if path.is_empty() {
            return Ok(None);
        }
        let path = PathBuf::from(path);
        let parameters: BTreeMap<String, String> = ros
            .start_values()
            .iter()
            .filter(|(name, _)| name.as_str() != "checkpoint")
            .map(|(name, value)| (name.clone(), shown(value)))
            .collect();
        let mut temporary = path.clone().into_os_string();
        temporary.push(".tmp");
        let checkpoint = Self {
            path: path.clone(),
            temporary: temporary.into(),
            node: node.to_owned(),
            parameters,
            written: None,
            failed: false,
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Some((checkpoint, None))),
            Err(e) => return Err(anyhow!("reading checkpoint {}: {e}", path.display())),
        };
        let file: File<T> = serde_json::from_str(&text).with_context(|| {
            format!("checkpoint {} is not a {node} checkpoint; remove it to start afresh", path.display())
        })?;
        checkpoint.check(&file.node, &file.parameters)?;
        Ok(Some((checkpoint, Some(file.state))))
    }

    fn check(&self, node: &str, parameters: &BTreeMap<String, String>) -> anyhow::Result<()> {
        let remove = || format!("remove {} to start afresh", self.path.display());
        if node != self.node {
            return Err(anyhow!(
                "checkpoint {} belongs to a {node} node, not to this {}; {}",
                self.path.display(),
                self.node,
                remove()
            ));
        }
        let names: std::collections::BTreeSet<&String> =
            parameters.keys().chain(self.parameters.keys()).collect();
        for name in names {
            let (there, here) = (parameters.get(name), self.parameters.get(name));
            if there != here {
                let show = |v: Option<&String>| v.cloned().unwrap_or_else(|| "not set".into());
                return Err(anyhow!(
                    "checkpoint {} was written with other parameters: '{name}' is {} there and {} here; \
                     start the node with the arguments it had, or {}",
                    self.path.display(),
                    show(there),
                    show(here),
                    remove()
                ));
            }
        }
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `state` unless revision `revision` is written already. A
    /// failure is logged (the first, and again after a success) and the
    /// node goes on: the episode is not stopped for want of a checkpoint.
    pub fn write<T: Serialize>(&mut self, ros: &RosNode, revision: u64, state: &T) {
        if self.written == Some(revision) {
            return;
        }
        match self.write_file(state) {
            Ok(()) => {
                self.written = Some(revision);
                self.failed = false;
            }
            Err(e) => {
                if !self.failed {
                    ros.log(LogLevel::Error, &format!("writing checkpoint {}: {e:#}", self.path.display()));
                }
                self.failed = true;
            }
        }
    }

    fn write_file<T: Serialize>(&self, state: &T) -> anyhow::Result<()> {
        let file = File { node: self.node.clone(), parameters: self.parameters.clone(), state };
        let text = serde_json::to_vec(&file).context("serialising")?;
        // No fsync: a checkpoint survives the node's death, which is what
        // it is for; the kernel still has the file when the node is gone.
        let mut out = std::fs::File::create(&self.temporary)
            .with_context(|| format!("creating {}", self.temporary.display()))?;
        out.write_all(&text).with_context(|| format!("writing {}", self.temporary.display()))?;
        drop(out);
        std::fs::rename(&self.temporary, &self.path)
            .with_context(|| format!("renaming {} to {}", self.temporary.display(), self.path.display()))
    }
}

/// A parameter value as text, for comparing start parameters.
fn shown(value: &ParameterValue) -> String {
    match value {
        ParameterValue::String(s) => format!("'{s}'"),
        other => format!("{other:?}"),
    }
}
