//! The configured missions: the embedded reference plus every `*.json`
//! mission data file of the mission directory, read and checked at start.
//! A month's mission (with its mean profile) is built once and kept, since
//! the reference's monthly means come from parsing the RRA tables.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use anyhow::{bail, Context};
use serde::Serialize;

use crate::engine::error::CaseError;
use crate::engine::models::case::{parse_json, MissionCase};
use crate::engine::reference::MissionData;

/// Where a mission came from.
#[derive(Debug, Clone, Serialize)]
pub struct MissionSource {
    /// `embedded` or the file path.
    pub source: String,
}

/// One loaded mission.
#[derive(Debug)]
pub struct LoadedMission {
    /// The data.
    pub data: MissionData,
    /// Where from.
    pub source: String,
    months: Mutex<[Option<Arc<MissionCase>>; 12]>,
}

impl LoadedMission {
    fn new(data: MissionData, source: String) -> Self {
        LoadedMission {
            data,
            source,
            months: Mutex::new(Default::default()),
        }
    }

    /// The mission with the month's mean profile (docs/MODEL.md §11), cached.
    pub fn for_month(&self, month: u8) -> Result<Arc<MissionCase>, CaseError> {
        crate::engine::reference::check_month(month)?;
        let i = month as usize - 1;
        if let Some(m) = self.months.lock().unwrap_or_else(|e| e.into_inner())[i].clone() {
            return Ok(m);
        }
        // Built outside the lock: two racing builds give equal values.
        let m = Arc::new(self.data.mission_for_month(month)?);
        self.months.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(m.clone());
        Ok(m)
    }
}

/// All missions, by id.
#[derive(Debug, Default)]
pub struct Missions {
    by_id: BTreeMap<String, Arc<LoadedMission>>,
}

impl Missions {
    /// The embedded reference and the directory's files. A file that does
    /// not parse, a duplicate id, or a mission whose January case does not
    /// validate stops the start with the file and field named.
    pub fn load(dir: Option<&Path>) -> anyhow::Result<Missions> {
        let mut m = Missions::default();
        m.insert(MissionData::reference(), "embedded".to_string())?;
        if let Some(dir) = dir {
            let mut files: Vec<_> = std::fs::read_dir(dir)
                .with_context(|| format!("mission_dir {}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("json"))
                .collect();
            files.sort();
            for f in files {
                let text = std::fs::read_to_string(&f)
                    .with_context(|| format!("mission file {}", f.display()))?;
                let data: MissionData = parse_json(&text)
                    .map_err(|e| anyhow::anyhow!("mission file {}: {e}", f.display()))?;
                m.insert(data, f.display().to_string())?;
            }
        }
        Ok(m)
    }

    /// Only the embedded reference (tests).
    pub fn reference_only() -> Missions {
        let mut m = Missions::default();
        m.by_id.insert(
            MissionData::reference().id.clone(),
            Arc::new(LoadedMission::new(
                MissionData::reference(),
                "embedded".into(),
            )),
        );
        m
    }

    fn insert(&mut self, data: MissionData, source: String) -> anyhow::Result<()> {
        if data.id.is_empty() || !super::ids::is_valid_id(&data.id) {
            bail!(
                "{source}: mission id {:?} must be 1-64 characters of A-Z a-z 0-9 . _ -",
                data.id
            );
        }
        if let Some(prev) = self.by_id.get(&data.id) {
            bail!(
                "{source}: mission id {:?} is already defined by {}",
                data.id,
                prev.source
            );
        }
        data.check().map_err(|e| anyhow::anyhow!("{source}: {e}"))?;
        let case = data
            .case_for_month(1, None)
            .map_err(|e| anyhow::anyhow!("{source}: {e}"))?;
        crate::engine::models::model::Model::from_case(&case)
            .map_err(|e| anyhow::anyhow!("{source}: {e}"))?;
        let loaded = Arc::new(LoadedMission::new(data, source));
        self.by_id.insert(loaded.data.id.clone(), loaded);
        Ok(())
    }

    /// A mission by id.
    pub fn get(&self, id: &str) -> Option<Arc<LoadedMission>> {
        self.by_id.get(id).cloned()
    }

    /// Every mission, by id.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<LoadedMission>> {
        self.by_id.values()
    }

    /// Number of missions.
    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    /// No mission at all.
    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }
}
