//! Per-particle output fields: named columns with 1 or more components, shared by the VTU and
//! CSV writers.

/// One named field, `components` values per particle (row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// Name (a VTK array name / CSV column prefix).
    pub name: String,
    /// Components per particle.
    pub components: usize,
    /// Values, `components * particles` of them.
    pub values: Vec<f64>,
    /// Written as integers (tags, counts, flags).
    pub integer: bool,
}

/// Points and their fields.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointData {
    /// Positions padded to 3D.
    pub points: Vec<[f64; 3]>,
    /// The fields.
    pub fields: Vec<Field>,
    /// Names of the boundary parts (the values of the `boundary` field index them); written
    /// to a `.vtu` as field data.
    pub part_names: Vec<String>,
}

impl PointData {
    /// Points from positions in `D` dimensions (padded with zeros to 3D).
    pub fn new<const D: usize>(positions: &[[f64; D]]) -> Self {
        Self {
            points: positions
                .iter()
                .map(|p| std::array::from_fn(|k| if k < D { p[k] } else { 0.0 }))
                .collect(),
            fields: Vec::new(),
            part_names: Vec::new(),
        }
    }

    /// Adds a scalar field.
    ///
    /// # Panics
    /// If the length is not the number of points.
    pub fn scalar(&mut self, name: &str, values: Vec<f64>) -> &mut Self {
        assert_eq!(values.len(), self.points.len(), "field {name}: length");
        self.fields.push(Field {
            name: name.into(),
            components: 1,
            values,
            integer: false,
        });
        self
    }

    /// Adds an integer field.
    ///
    /// # Panics
    /// If the length is not the number of points.
    pub fn integer(&mut self, name: &str, values: impl IntoIterator<Item = i64>) -> &mut Self {
        let values: Vec<f64> = values.into_iter().map(|v| v as f64).collect();
        assert_eq!(values.len(), self.points.len(), "field {name}: length");
        self.fields.push(Field {
            name: name.into(),
            components: 1,
            values,
            integer: true,
        });
        self
    }

    /// Adds a vector field; `D`-vectors are padded to 3 components (ParaView's convention).
    ///
    /// # Panics
    /// If the length is not the number of points.
    pub fn vector<const D: usize>(&mut self, name: &str, values: &[[f64; D]]) -> &mut Self {
        assert_eq!(values.len(), self.points.len(), "field {name}: length");
        let v = values
            .iter()
            .flat_map(|x| (0..3).map(move |k| if k < D { x[k] } else { 0.0 }))
            .collect();
        self.fields.push(Field {
            name: name.into(),
            components: 3,
            values: v,
            integer: false,
        });
        self
    }

    /// Adds a field with `components` values per point, unpadded.
    ///
    /// # Panics
    /// If the length is not `components` times the number of points.
    pub fn components(&mut self, name: &str, components: usize, values: Vec<f64>) -> &mut Self {
        assert_eq!(
            values.len(),
            components * self.points.len(),
            "field {name}: length"
        );
        self.fields.push(Field {
            name: name.into(),
            components,
            values,
            integer: false,
        });
        self
    }

    /// Puts the rows back in input order: row `k` moves to row `order[k]` (the inverse of
    /// [`crate::cloud::order::permute`], for a cloud renumbered by `order`).
    ///
    /// # Panics
    /// If `order` does not have one entry per point or is not a permutation.
    pub fn restore_order(&mut self, order: &[u32]) {
        use crate::cloud::order::unpermute;
        assert_eq!(order.len(), self.points.len(), "restore_order: length");
        self.points = unpermute(&self.points, order);
        for f in &mut self.fields {
            let c = f.components;
            let mut out = vec![0.0; f.values.len()];
            for (k, &i) in order.iter().enumerate() {
                out[i as usize * c..(i as usize + 1) * c]
                    .copy_from_slice(&f.values[k * c..(k + 1) * c]);
            }
            f.values = out;
        }
    }

    /// The field called `name`.
    pub fn get(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}
