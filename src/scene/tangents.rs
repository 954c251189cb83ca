//! Tangents for normal maps where a mesh has no TANGENT attribute: glTF
//! asks for MikkTSpace (Mikkelsen 2008), the tangent space that the tools
//! baking normal maps (Blender, Substance, xNormal) use, so the `mikktspace`
//! crate computes them, per corner, from the object-space positions,
//! normals and the normal map's texture coordinates.
//!
//! glTF's texture coordinates have v growing down the image while a normal
//! map's +Y (green) points up it, so MikkTSpace sees (u, 1 - v): its
//! bitangent then points along -v, where glTF's TANGENT puts
//! w cross(normal, tangent).

use glam::Vec3;

struct Mesh<'a> {
    positions: &'a [Vec3],
    normals: Option<&'a [Vec3]>,
    uvs: Option<&'a [[f32; 2]]>,
    corners: &'a [[u32; 3]],
    out: Vec<[[f32; 4]; 3]>,
}

impl Mesh<'_> {
    fn vertex(&self, face: usize, vert: usize) -> usize {
        self.corners[face][vert] as usize
    }
}

impl mikktspace::Geometry for Mesh<'_> {
    fn num_faces(&self) -> usize {
        self.corners.len()
    }

    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }

    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.positions[self.vertex(face, vert)].into()
    }

    /// The vertex normal, or (glTF's flat shading without NORMAL) the face's.
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        match self.normals {
            Some(n) => n[self.vertex(face, vert)].into(),
            None => {
                let p = self.corners[face].map(|i| self.positions[i as usize]);
                (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero().into()
            }
        }
    }

    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        let [u, v] = self.uvs.map_or([0.0; 2], |uv| uv[self.vertex(face, vert)]);
        [u, 1.0 - v]
    }

    fn set_tangent_encoded(&mut self, tangent: [f32; 4], face: usize, vert: usize) {
        self.out[face][vert] = tangent;
    }
}

/// Per corner of each triangle (`corners` index `positions`), the unit
/// tangent (xyz) and bitangent sign (w) of MikkTSpace; a corner it leaves
/// undefined (a triangle without texture-space area) gets (1, 0, 0, 1),
/// which the kernels orthogonalise against the normal.
pub fn generate(
    positions: &[Vec3],
    normals: Option<&[Vec3]>,
    uvs: Option<&[[f32; 2]]>,
    corners: &[[u32; 3]],
) -> Vec<[[f32; 4]; 3]> {
    let mut mesh = Mesh { positions, normals, uvs, corners, out: vec![[[1.0, 0.0, 0.0, 1.0]; 3]; corners.len()] };
    if corners.is_empty() || !mikktspace::generate_tangents(&mut mesh) {
        return mesh.out;
    }
    for t in mesh.out.iter_mut().flatten() {
        let v = Vec3::new(t[0], t[1], t[2]);
        if !v.is_finite() || v.length_squared() == 0.0 {
            *t = [1.0, 0.0, 0.0, 1.0];
        }
    }
    mesh.out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quad in the xy plane facing +z with u along +x and v down (-y),
    /// as glTF lays out an image: the tangent is +x and the bitangent
    /// w cross(n, t) is +y, the image's up.
    #[test]
    fn tangent_follows_u_and_bitangent_the_image_up() {
        let positions =
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
        let normals = [Vec3::Z; 4];
        let uvs = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        let corners = [[0, 1, 2], [0, 2, 3]];
        for t in generate(&positions, Some(&normals), Some(&uvs), &corners).iter().flatten() {
            let tangent = Vec3::new(t[0], t[1], t[2]);
            assert!((tangent - Vec3::X).length() < 1e-6, "{t:?}");
            assert!((Vec3::Z.cross(tangent) * t[3] - Vec3::Y).length() < 1e-6, "{t:?}");
        }
        // Mirrored in u: the tangent turns to -x, the bitangent stays +y.
        let mirrored = uvs.map(|[u, v]| [1.0 - u, v]);
        for t in generate(&positions, None, Some(&mirrored), &corners).iter().flatten() {
            let tangent = Vec3::new(t[0], t[1], t[2]);
            assert!((tangent + Vec3::X).length() < 1e-6, "{t:?}");
            assert!((Vec3::Z.cross(tangent) * t[3] - Vec3::Y).length() < 1e-6, "{t:?}");
        }
    }
}
