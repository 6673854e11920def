//! Midpoint subdivision (each triangle split in four at its edge midpoints, no smoothing),
//! carrying per-vertex attributes by averaging the two ends of each split edge.
use std::collections::HashMap;

/// A triangle mesh with per-vertex skinning weights (dense, `joints` per vertex) and labels.
#[derive(Clone, Debug)]
pub struct Mesh {
    /// [V,3]
    pub positions: Vec<f64>,
    /// [F,3]
    pub faces: Vec<u32>,
    /// [V, joints]
    pub weights: Vec<f64>,
    pub joints: usize,
    /// [V]
    pub parts: Vec<u8>,
    /// For each vertex a subdivision added, the two ends of the edge it splits (earlier
    /// vertices, so any per-vertex attribute can be carried afterwards in index order).
    pub midpoints: Vec<(u32, u32)>,
}

impl Mesh {
    pub fn num_vertices(&self) -> usize {
        self.positions.len() / 3
    }

    /// One midpoint subdivision.
    pub fn subdivide(&self) -> Mesh {
        let j = self.joints;
        let mut out = self.clone();
        out.faces.clear();
        let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, out: &mut Mesh| -> u32 {
            let key = (a.min(b), a.max(b));
            if let Some(&m) = midpoint.get(&key) {
                return m;
            }
            let m = out.num_vertices() as u32;
            let (a, b) = (a as usize, b as usize);
            for k in 0..3 {
                out.positions.push(0.5 * (self.positions[3 * a + k] + self.positions[3 * b + k]));
            }
            for k in 0..j {
                out.weights.push(0.5 * (self.weights[a * j + k] + self.weights[b * j + k]));
            }
            // A split edge between two parts belongs to the body.
            out.parts.push(if self.parts[a] == self.parts[b] { self.parts[a] } else { 0 });
            out.midpoints.push((a as u32, b as u32));
            midpoint.insert(key, m);
            m
        };
        for f in self.faces.chunks(3) {
            let (a, b, c) = (f[0], f[1], f[2]);
            let (ab, bc, ca) = (mid(a, b, &mut out), mid(b, c, &mut out), mid(c, a, &mut out));
            out.faces.extend([a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca]);
        }
        out
    }

    /// Vertices the subdivisions started from.
    pub fn base_vertices(&self) -> usize {
        self.num_vertices() - self.midpoints.len()
    }

    /// Carries a sparse per-vertex attribute of the base mesh (`dim` values per vertex, `None`
    /// for all zero) to every vertex, as the positions were: midpoints average their edge's ends.
    pub fn carry_sparse(&self, base: Vec<Option<Vec<f32>>>, dim: usize) -> Vec<Option<Vec<f32>>> {
        let mut out = base;
        debug_assert_eq!(out.len(), self.base_vertices());
        for &(a, b) in &self.midpoints {
            let v = match (&out[a as usize], &out[b as usize]) {
                (None, None) => None,
                (x, y) => {
                    let zero = vec![0.0; dim];
                    let (x, y) = (x.as_ref().unwrap_or(&zero), y.as_ref().unwrap_or(&zero));
                    Some(x.iter().zip(y).map(|(p, q)| 0.5 * (p + q)).collect())
                }
            };
            out.push(v);
        }
        out
    }
}

/// A mesh's texture layout: coordinates [T,2] and the triangles' corners in them [F,3],
/// parallel to the mesh's faces (seams have several coordinates per vertex).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UvMesh {
    pub coords: Vec<f64>,
    pub faces: Vec<u32>,
}

impl UvMesh {
    /// One midpoint subdivision in `Mesh::subdivide`'s face order, so that the faces stay
    /// parallel.
    pub fn subdivide(&self) -> UvMesh {
        let mut out = UvMesh { coords: self.coords.clone(), faces: Vec::with_capacity(4 * self.faces.len()) };
        let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, out: &mut UvMesh| -> u32 {
            *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let m = (out.coords.len() / 2) as u32;
                let (a, b) = (a as usize, b as usize);
                for k in 0..2 {
                    out.coords.push(0.5 * (self.coords[2 * a + k] + self.coords[2 * b + k]));
                }
                m
            })
        };
        for f in self.faces.chunks(3) {
            let (a, b, c) = (f[0], f[1], f[2]);
            let (ab, bc, ca) = (mid(a, b, &mut out), mid(b, c, &mut out), mid(c, a, &mut out));
            out.faces.extend([a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca]);
        }
        out
    }

    /// [N,2] per vertex of a mesh with triangles `faces`: the coordinates of the first corner
    /// that uses it (a vertex on a seam takes one side's; a vertex no triangle uses gets 0).
    pub fn per_vertex(&self, faces: &[u32], n: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; 2 * n];
        let mut seen = vec![false; n];
        for (&v, &t) in faces.iter().zip(&self.faces) {
            let v = v as usize;
            if !seen[v] {
                seen[v] = true;
                out[2 * v] = self.coords[2 * t as usize] as f32;
                out[2 * v + 1] = self.coords[2 * t as usize + 1] as f32;
            }
        }
        out
    }
}
