"""Mesa llvmpipe (through moderngl, headless EGL): the peer the benchmarks compare against.

The GLSL programs implement the same illumination model as ``shading.illumination`` (one
material, any number of point/directional lights, Phong or Blinn-Phong) in the three
shading modes, so both renderers do comparable work: flat (lit once per face at its
centroid, ``flat`` varyings), Gouraud (lit per vertex) and Phong (lit per fragment).
Timed work: clear + draw + glReadPixels of the colour buffer, mesh already uploaded.

With ``outputs="all"`` (what our renderer produces by default) the fragment shader also
writes the world normal, object id, face id (``gl_PrimitiveID``) and view depth
(``1 / gl_FragCoord.w``: clip w is the distance along the view axis) into four more render
targets, and all five are read back.
"""

import os

import numpy as np

from rasterizer.scene import Scene

__all__ = ["LlvmpipeRenderer", "available"]

_MAX_LIGHTS = 8

_LIGHTING = """
uniform int n_lights;
uniform int light_kind[8];      // 0 point, 1 directional
uniform vec3 light_vec[8];      // position, or unit vector to the light
uniform vec3 light_rgb[8];
uniform vec3 ambient;
uniform vec3 kd, ka, ks;
uniform float shininess;
uniform int blinn;
uniform vec3 eye;
vec3 shade(vec3 p, vec3 n) {
    vec3 v = normalize(eye - p);
    vec3 c = ka * ambient;
    for (int i = 0; i < n_lights; ++i) {
        vec3 s = light_kind[i] == 0 ? normalize(light_vec[i] - p) : light_vec[i];
        float sn = dot(s, n);
        if (sn <= 0.0) continue;
        float spec = blinn == 1 ? max(0.0, dot(n, normalize(s + v)))
                                : max(0.0, dot(2.0 * sn * n - s, v));
        c += kd * light_rgb[i] * sn + ks * light_rgb[i] * pow(spec, shininess);
    }
    return c;
}
"""

_VERTEX = {
    "phong": """#version 330
in vec3 in_pos; in vec3 in_normal;
uniform mat4 view_proj;
out vec3 p; out vec3 n;
void main() { p = in_pos; n = in_normal; gl_Position = view_proj * vec4(in_pos, 1.0); }
""",
    "gouraud": "#version 330\n" + _LIGHTING + """
in vec3 in_pos; in vec3 in_normal;
uniform mat4 view_proj;
out vec3 color; out vec3 n;
void main() { color = shade(in_pos, normalize(in_normal)); n = in_normal;
              gl_Position = view_proj * vec4(in_pos, 1.0); }
""",
    "flat": "#version 330\n" + _LIGHTING + """
in vec3 in_pos; in vec3 in_normal; in vec3 in_centroid;
uniform mat4 view_proj;
flat out vec3 color; flat out vec3 n;
void main() { color = shade(in_centroid, in_normal); n = in_normal;
              gl_Position = view_proj * vec4(in_pos, 1.0); }
""",
}

#: Extra fragment outputs for outputs="all" (the colour stays at location 0).
_ALL_OUTPUTS = """
layout(location = 1) out vec3 out_normal;
layout(location = 2) out int out_object;
layout(location = 3) out int out_face;
layout(location = 4) out float out_depth;
void write_buffers(vec3 normal) {
    out_normal = normal; out_object = 0; out_face = gl_PrimitiveID;
    out_depth = 1.0 / gl_FragCoord.w;
}
"""

_FRAGMENT = {
    "phong": "#version 330\n" + _LIGHTING + """
in vec3 p; in vec3 n; layout(location = 0) out vec4 frag;
BUFFERS
void main() { vec3 nn = normalize(n); frag = vec4(clamp(shade(p, nn), 0.0, 1.0), 1.0);
              WRITE }
""",
    "gouraud": """#version 330
in vec3 color; in vec3 n; layout(location = 0) out vec4 frag;
BUFFERS
void main() { frag = vec4(clamp(color, 0.0, 1.0), 1.0); vec3 nn = normalize(n); WRITE }
""",
    "flat": """#version 330
flat in vec3 color; flat in vec3 n; layout(location = 0) out vec4 frag;
BUFFERS
void main() { frag = vec4(clamp(color, 0.0, 1.0), 1.0); vec3 nn = n; WRITE }
""",
}


def _fragment(mode, all_outputs):
    src = _FRAGMENT[mode]
    if all_outputs:
        return src.replace("BUFFERS", _ALL_OUTPUTS).replace("WRITE", "write_buffers(nn);")
    return src.replace("BUFFERS", "").replace("WRITE", "")


def available():
    """(True, "") when moderngl can open a headless EGL context, else (False, reason)."""
    try:
        import moderngl
    except ImportError:
        return False, "moderngl is not installed (pip install '.[bench]')"
    try:
        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # moderngl raises plain Exception when EGL is missing
        return False, f"no EGL context: {exc}"
    ctx.release()
    return True, ""


class LlvmpipeRenderer:
    """Render one object of a scene with llvmpipe; ``render()`` returns (H, W, 3) uint8
    (with ``outputs="all"``: a tuple of colour, normal, object id, face id and depth).

    ``LP_NUM_THREADS`` is set to 2 unless already set (llvmpipe reads it on context
    creation); the process should not have created another GL context before.
    """

    def __init__(self, scene, width, height, outputs="color", samples=1):
        if not isinstance(scene, Scene) or len(scene.objects) != 1:
            raise ValueError("scene: the llvmpipe peer renders scenes with exactly one object")
        os.environ.setdefault("LP_NUM_THREADS", "2")
        import moderngl
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.width, self.height = width, height
        obj = scene.objects[0]
        mode = obj.shading
        if mode not in _VERTEX:
            raise ValueError(f"shading: llvmpipe peer supports flat/gouraud/phong, got {mode!r}")
        if outputs not in ("color", "all"):
            raise ValueError(f"outputs: 'color' or 'all', got {outputs!r}")
        self.all_outputs = outputs == "all"
        if samples > 1 and self.all_outputs:
            raise ValueError("samples: multisampling is timed on colour only (integer id "
                             "targets cannot be resolved by a blit)")
        self.samples = samples
        self.prog = self.ctx.program(vertex_shader=_VERTEX[mode],
                                     fragment_shader=_fragment(mode, self.all_outputs))
        world = (np.c_[obj.mesh.vertices, np.ones(len(obj.mesh.vertices))] @ obj.transform.T)[:, :3]
        normals = obj.mesh.normals @ obj.normal_matrix.T
        faces = obj.mesh.faces
        if mode == "flat":   # unindexed: every corner carries its face's normal and centroid
            corners = world[faces]
            fn = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
            data = np.concatenate([corners, np.repeat(fn[:, None], 3, 1),
                                   np.repeat(corners.mean(1, keepdims=True), 3, 1)], axis=2)
            vbo = self.ctx.buffer(data.astype("f4").tobytes())
            self.vao = self.ctx.vertex_array(
                self.prog, [(vbo, "3f 3f 3f", "in_pos", "in_normal", "in_centroid")])
        else:
            vbo = self.ctx.buffer(np.c_[world, normals].astype("f4").tobytes())
            ibo = self.ctx.buffer(faces.astype("i4").tobytes())
            self.vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f", "in_pos", "in_normal")],
                                             index_buffer=ibo)
        size = (width, height)
        if self.all_outputs:
            self.targets = [self.ctx.texture(size, 4, dtype="f1"),
                            self.ctx.texture(size, 3, dtype="f4"),
                            self.ctx.texture(size, 1, dtype="i4"),
                            self.ctx.texture(size, 1, dtype="i4"),
                            self.ctx.texture(size, 1, dtype="f4")]
            self.fbo = self.ctx.framebuffer(color_attachments=self.targets,
                                            depth_attachment=self.ctx.depth_renderbuffer(size))
        elif samples > 1:       # draw multisampled, resolve by a blit, read the resolved one
            self.fbo = self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer(size, 4, samples=samples)],
                depth_attachment=self.ctx.depth_renderbuffer(size, samples=samples))
            self.resolved = self.ctx.simple_framebuffer(size, components=4)
        else:
            self.fbo = self.ctx.simple_framebuffer(size, components=4)
        self.fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.background = tuple(scene.background) + (1.0,)
        m = obj.material
        uniforms = dict(kd=tuple(m.diffuse), ka=tuple(m.ambient), ks=tuple(m.specular),
                        shininess=float(m.shininess), blinn=int(obj.illumination == "blinn-phong"),
                        ambient=tuple(scene.ambient))
        if mode == "gouraud" or mode == "flat" or mode == "phong":
            self._set_lights(scene)
        for name, value in uniforms.items():
            if name in self.prog:
                self.prog[name].value = value
        self.set_camera(scene.camera)

    def _set_lights(self, scene):
        from shading.lights import pack_lights
        packed = pack_lights(scene.lights[:_MAX_LIGHTS])
        kinds, vectors, rgb = packed[:, 0].astype(int), packed[:, 1:4], packed[:, 4:7]
        n = len(kinds)
        pad = _MAX_LIGHTS - n
        self.prog["n_lights"].value = n
        self.prog["light_kind"].value = list(kinds.tolist()) + [0] * pad
        self.prog["light_vec"].value = [tuple(v) for v in vectors] + [(0.0, 0.0, 0.0)] * pad
        self.prog["light_rgb"].value = [tuple(v) for v in rgb] + [(0.0, 0.0, 0.0)] * pad

    def set_camera(self, camera):
        vp = camera.view_projection(self.width, self.height)
        self.prog["view_proj"].write(vp.T.astype("f4").tobytes())   # column-major
        if "eye" in self.prog:
            self.prog["eye"].value = tuple(camera.eye)

    def render(self):
        """Clear, draw, read back: (H, W, 3) uint8 with row 0 at the top (and the other
        buffers with outputs="all"), in this renderer's own GL context (made current: with
        two renderers alive, the other's was, and this one's frames drew nothing)."""
        with self.ctx:
            return self._render()

    def _render(self):
        self.fbo.use()          # a resolve blit may have left another framebuffer bound
        self.fbo.clear(*self.background, depth=1.0)
        self.vao.render()
        h, w = self.height, self.width
        source = self.fbo
        if self.samples > 1:
            self.ctx.copy_framebuffer(self.resolved, self.fbo)
            source = self.resolved
        color = np.frombuffer(source.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
        if not self.all_outputs:
            return color
        normal = np.frombuffer(self.fbo.read(components=3, attachment=1, dtype="f4"),
                               np.float32).reshape(h, w, 3)[::-1]
        ids = [np.frombuffer(self.fbo.read(components=1, attachment=k, dtype="i4"),
                             np.int32).reshape(h, w)[::-1] for k in (2, 3)]
        depth = np.frombuffer(self.fbo.read(components=1, attachment=4, dtype="f4"),
                              np.float32).reshape(h, w)[::-1]
        return color, normal, ids[0], ids[1], depth

    def release(self):
        self.ctx.release()
