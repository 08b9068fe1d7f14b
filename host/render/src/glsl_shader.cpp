// SPDX-License-Identifier: Apache-2.0
#include "sparkle/glsl_shader.hpp"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#define GL_GLEXT_PROTOTYPES
#include <GL/gl.h>
#include <GL/glext.h>
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace sparkle {
namespace {

std::string egl_error(const char* call) {
    char text[96];
    std::snprintf(text, sizeof text, "%s failed (EGL error 0x%04x)", call, unsigned(eglGetError()));
    return text;
}

// An RGBA float image of an exported texture (OpenEXR converts half to float exactly); channels
// the file lacks read as 0.
struct Rgba {
    int width = 0, height = 0;
    std::vector<float> pixels;
};
Rgba read_rgba(const std::string& path) {
    try {
        Imf::InputFile file(path.c_str());
        const Imath::Box2i w = file.header().dataWindow();
        Rgba image;
        image.width = w.max.x - w.min.x + 1;
        image.height = w.max.y - w.min.y + 1;
        image.pixels.assign(size_t(image.width) * image.height * 4, 0.0f);
        Imf::FrameBuffer frame;
        const size_t xs = 4 * sizeof(float), ys = xs * size_t(image.width);
        char* base = (char*)image.pixels.data() - (w.min.x * xs + w.min.y * ys);
        const char* names[4] = {"R", "G", "B", "A"};
        for (int c = 0; c < 4; ++c)
            frame.insert(names[c], Imf::Slice(Imf::FLOAT, base + c * sizeof(float), xs, ys, 1, 1, 0.0));
        file.setFrameBuffer(frame);
        file.readPixels(w.min.y, w.max.y);
        return image;
    } catch (const std::exception& e) {
        throw GlslError("cannot read the exported texture " + path + ": " + e.what());
    }
}

GLuint compile(GLenum kind, const std::string& source, const char* what) {
    GLuint shader = glCreateShader(kind);
    const char* text = source.c_str();
    glShaderSource(shader, 1, &text, nullptr);
    glCompileShader(shader);
    GLint ok = 0;
    glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        GLint length = 0;
        glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
        std::string log(size_t(std::max(length, 1)), '\0');
        glGetShaderInfoLog(shader, length, nullptr, log.data());
        glDeleteShader(shader);
        throw GlslError(std::string("the ") + what + " shader does not compile: " + log);
    }
    return shader;
}

// The pass: a triangle over the viewport; each fragment shades the pixel of its index.
const char* kVertexShader = R"(#version 450
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)";
const char* kFragmentMain = R"(
struct SpkPixel { vec4 l_footprint; vec4 v; vec4 position; vec4 half_object; };
layout(std430, binding = 0) readonly buffer SpkPixels { SpkPixel spk_pixels[]; };
uniform SpkLutInfo spk_info;
uniform uint spk_seed;
uniform int spk_width;
uniform int spk_count;
// 0: spk_shade's delta; 1: the lookup at level floor(l) (mean.RGB, N); 2: its law (q0, q10, q19, k);
// 3: (outsideDomain, N, k, 0)
uniform int spk_output;
layout(location = 0) out vec4 spk_delta;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    int i = p.y * spk_width + p.x;
    if (i >= spk_count) {
        spk_delta = vec4(0.0);
        return;
    }
    SpkPixel px = spk_pixels[i];
    if (spk_output == 0) {
        spk_delta = vec4(spk_shade(spk_info, px.l_footprint.xyz, px.v.xyz, px.half_object.xyz, px.l_footprint.w,
                                   px.position.xy, spk_seed), 1.0);
        return;
    }
    int k = int(floor(spk_level_of_footprint(spk_info, px.l_footprint.w)));
    SpkStats st = spk_lookup(spk_info, px.l_footprint.xyz, px.v.xyz, k);
    spk_delta = spk_output == 1   ? vec4(st.mean, st.count)
                : spk_output == 2 ? vec4(st.q[0], st.q[10], st.q[19], float(k))
                                  : vec4(st.outsideDomain ? 1.0 : 0.0, st.count, float(k), 0.0);
}
)";

}  // namespace

extern const char* const kEmbeddedGlsl;
const char* embedded_glsl_source() { return kEmbeddedGlsl; }

struct GlslShader::State {
    EGLDisplay display = EGL_NO_DISPLAY;
    EGLContext context = EGL_NO_CONTEXT;
    GLuint program = 0, vao = 0;
    GLuint textures[6] = {};
    State() = default;
    State(const State&) = delete;
    State& operator=(const State&) = delete;
    State(State&&) = delete;
    State& operator=(State&&) = delete;
    ~State() {
        if (display == EGL_NO_DISPLAY) return;
        if (context != EGL_NO_CONTEXT) {
            eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context);
            glDeleteTextures(6, textures);
            if (program) glDeleteProgram(program);
            if (vao) glDeleteVertexArrays(1, &vao);
            eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
            eglDestroyContext(display, context);
        }
        eglTerminate(display);
    }
};

GlslShader::GlslShader(const std::string& shader_source, const std::string& export_folder, bool exact_filter)
    : state_(std::make_unique<State>()) {
    State& s = *state_;
    // Headless: Mesa's surfaceless platform (no window system), else the default display.
    s.display = eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (s.display == EGL_NO_DISPLAY) s.display = eglGetDisplay(EGL_DEFAULT_DISPLAY);
    if (s.display == EGL_NO_DISPLAY) throw GlslError(egl_error("eglGetPlatformDisplay and eglGetDisplay"));
    EGLint major = 0, minor = 0;
    if (!eglInitialize(s.display, &major, &minor)) {
        s.display = EGL_NO_DISPLAY;
        throw GlslError(egl_error("eglInitialize") +
                        " (headless OpenGL needs Mesa's EGL: Debian libegl-mesa0 and libgl1-mesa-dri)");
    }
    if (!eglBindAPI(EGL_OPENGL_API)) throw GlslError(egl_error("eglBindAPI(EGL_OPENGL_API)"));
    const EGLint config_attributes[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
    EGLConfig config = nullptr;
    EGLint configs = 0;
    if (!eglChooseConfig(s.display, config_attributes, &config, 1, &configs) || configs < 1)
        config = nullptr;  // EGL_KHR_no_config_context: a context without a surface needs none
    const EGLint context_attributes[] = {
        EGL_CONTEXT_MAJOR_VERSION,           4,       EGL_CONTEXT_MINOR_VERSION, 5, EGL_CONTEXT_OPENGL_PROFILE_MASK,
        EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
    s.context = eglCreateContext(s.display, config, EGL_NO_CONTEXT, context_attributes);
    if (s.context == EGL_NO_CONTEXT) throw GlslError(egl_error("eglCreateContext (OpenGL 4.5 core)"));
    if (!eglMakeCurrent(s.display, EGL_NO_SURFACE, EGL_NO_SURFACE, s.context))
        throw GlslError(egl_error("eglMakeCurrent (surfaceless)"));

    // The export's JSON: the header values the shader's SpkLutInfo takes, and the texture files.
    const std::string json_path = export_folder + "/sparkle_textures.json";
    std::ifstream in(json_path);
    if (!in)
        throw GlslError("cannot open " + json_path + " (write it with `sparkle export LUT -o " + export_folder + "`)");
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(in);
    } catch (const std::exception& e) {
        throw GlslError(json_path + ": " + e.what());
    }
    // Texture units 0..3 the texel arrays (spk_lut[4]), 4 the law, 5 the light table (§7).
    glGenTextures(6, s.textures);
    auto sampler_state = [](GLenum target) {
        glTexParameteri(target, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
        glTexParameteri(target, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
        glTexParameteri(target, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
        glTexParameteri(target, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
        glTexParameteri(target, GL_TEXTURE_MAX_LEVEL, 0);
    };
    const int th = j.at("thetaHRes"), td = j.at("thetaDRes"), layers = j.at("layers");
    const char* names[4] = {"np0", "mean", "sparkle", "var"};
    for (int t = 0; t < 4; ++t) {
        const nlohmann::json* entry = nullptr;
        for (const auto& e : j.at("textures"))
            if (e.at("name") == names[t]) entry = &e;
        if (!entry) throw GlslError(json_path + " lists no texture " + names[t]);
        const Rgba image = read_rgba(export_folder + "/" + entry->at("file").get<std::string>());
        if (image.width != th || image.height != td * layers)
            throw GlslError(std::string("the exported texture ") + names[t] +
                            " is not thetaHRes x (layers * thetaDRes)");
        // RGBA16F where the export stored half (its values are halves: the upload is exact).
        const bool half = entry->value("storage", "float") == "half";
        glActiveTexture(GL_TEXTURE0 + t);
        glBindTexture(GL_TEXTURE_2D_ARRAY, s.textures[t]);
        glTexStorage3D(GL_TEXTURE_2D_ARRAY, 1, half ? GL_RGBA16F : GL_RGBA32F, th, td, layers);
        glTexSubImage3D(GL_TEXTURE_2D_ARRAY, 0, 0, 0, 0, th, td, layers, GL_RGBA, GL_FLOAT, image.pixels.data());
        sampler_state(GL_TEXTURE_2D_ARRAY);
    }
    const nlohmann::json& law = j.at("law");
    const int rows = law.at("rows"), columns = law.at("columns"), law_layers = law.at("layers");
    const Rgba law_image = read_rgba(export_folder + "/" + law.at("file").get<std::string>());
    if (law_image.width != rows || law_image.height != columns * law_layers)
        throw GlslError("the exported law texture is not rows x (5 * columns)");
    glActiveTexture(GL_TEXTURE4);
    glBindTexture(GL_TEXTURE_2D_ARRAY, s.textures[4]);
    glTexStorage3D(GL_TEXTURE_2D_ARRAY, 1, GL_RGBA32F, rows, columns, law_layers);
    glTexSubImage3D(GL_TEXTURE_2D_ARRAY, 0, 0, 0, 0, rows, columns, law_layers, GL_RGBA, GL_FLOAT,
                    law_image.pixels.data());
    sampler_state(GL_TEXTURE_2D_ARRAY);
    const nlohmann::json& light = j.at("light");
    const Rgba light_image = read_rgba(export_folder + "/" + light.at("file").get<std::string>());
    if (light_image.width != light.at("nodes").get<int>() || light_image.height != 1)
        throw GlslError("the exported light texture is not nodes x 1");
    glActiveTexture(GL_TEXTURE5);
    glBindTexture(GL_TEXTURE_2D, s.textures[5]);
    glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA32F, light_image.width, 1);
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, light_image.width, 1, GL_RGBA, GL_FLOAT, light_image.pixels.data());
    sampler_state(GL_TEXTURE_2D);

    // The program: the include after `#version 450` (its own comment says so), then the pass.
    std::string fragment = "#version 450\n";
    if (exact_filter) fragment += "#define SPK_LUT_EXACT_FILTER\n";
    fragment += shader_source + kFragmentMain;
    const GLuint vs = compile(GL_VERTEX_SHADER, kVertexShader, "vertex");
    GLuint fs = 0;
    try {
        fs = compile(GL_FRAGMENT_SHADER, fragment, "fragment (shaders/sparkle_lut.glsl)");
    } catch (...) {
        glDeleteShader(vs);
        throw;
    }
    s.program = glCreateProgram();
    glAttachShader(s.program, vs);
    glAttachShader(s.program, fs);
    glLinkProgram(s.program);
    glDeleteShader(vs);
    glDeleteShader(fs);
    GLint linked = 0;
    glGetProgramiv(s.program, GL_LINK_STATUS, &linked);
    if (!linked) {
        char log[4096] = {};
        glGetProgramInfoLog(s.program, sizeof log, nullptr, log);
        throw GlslError(std::string("the shaders do not link: ") + log);
    }
    glGenVertexArrays(1, &s.vao);
    glUseProgram(s.program);
    auto set_int = [&](const char* name, int v) { glUniform1i(glGetUniformLocation(s.program, name), v); };
    auto set_float = [&](const char* name, double v) { glUniform1f(glGetUniformLocation(s.program, name), float(v)); };
    set_int("spk_info.thetaHRes", th);
    set_int("spk_info.thetaDRes", td);
    set_int("spk_info.phiDRes", j.at("phiDRes"));
    set_int("spk_info.levels", j.at("levels"));
    set_float("spk_info.baseFootprint", j.at("baseFootprint"));
    set_float("spk_info.baseTexel", j.at("baseTexel"));
    set_float("spk_info.resinIndex", j.at("resinIndex"));
    set_float("spk_info.sourceRadius", j.at("sourceRadius"));
    set_float("spk_info.thetaHWarp", j.at("thetaHWarp"));
    set_float("spk_info.thetaHMax", j.at("thetaHMax"));
    set_float("spk_info.thetaDAirMax", j.at("thetaDAirMax"));
    set_int("spk_info.lawRows", rows);
    set_int("spk_info.lawColumns", columns);
    set_float("spk_info.lawLogNMin", law.at("logNMin"));
    set_float("spk_info.lawLogNStep", law.at("logNStep"));
    set_float("spk_info.lawCoordinateMin", law.at("coordinateMin"));
    set_float("spk_info.lawCoordinateStep", law.at("coordinateStep"));
    set_int("spk_info.lightNodes", light.at("nodes"));
    if (glGetError() != GL_NO_ERROR) throw GlslError("setting up the textures and the program raised a GL error");
}

GlslShader::~GlslShader() = default;

std::string GlslShader::renderer() const {
    eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, state_->context);
    const GLubyte* r = glGetString(GL_RENDERER);
    const GLubyte* v = glGetString(GL_VERSION);
    return std::string(r ? (const char*)r : "?") + ", OpenGL " + (v ? (const char*)v : "?");
}

std::vector<float> GlslShader::shade(const std::vector<ShadeInput>& inputs, int width, int height, unsigned seed,
                                     double* seconds, int output) {
    State& s = *state_;
    if (width < 1 || height < 1 || size_t(width) * height < inputs.size())
        throw std::invalid_argument("GlslShader::shade: the pass has fewer pixels than the inputs");
    eglMakeCurrent(s.display, EGL_NO_SURFACE, EGL_NO_SURFACE, s.context);
    std::vector<float> packed(std::max<size_t>(1, inputs.size()) * 16, 0.0f);
    for (size_t i = 0; i < inputs.size(); ++i) {
        const ShadeInput& p = inputs[i];
        float* q = &packed[16 * i];
        q[0] = p.l[0], q[1] = p.l[1], q[2] = p.l[2], q[3] = p.footprint;
        q[4] = p.v[0], q[5] = p.v[1], q[6] = p.v[2];
        q[8] = p.surface_mm[0], q[9] = p.surface_mm[1];
        q[12] = p.half_object[0], q[13] = p.half_object[1], q[14] = p.half_object[2];
    }
    GLuint buffer = 0, target = 0, fbo = 0;
    glGenBuffers(1, &buffer);
    glBindBuffer(GL_SHADER_STORAGE_BUFFER, buffer);
    glBufferData(GL_SHADER_STORAGE_BUFFER, GLsizeiptr(packed.size() * sizeof(float)), packed.data(), GL_STATIC_DRAW);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, buffer);
    glGenRenderbuffers(1, &target);
    glBindRenderbuffer(GL_RENDERBUFFER, target);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA32F, width, height);
    glGenFramebuffers(1, &fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, target);
    const bool complete = glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
    std::vector<float> rgba(size_t(width) * height * 4, 0.0f);
    if (complete) {
        glUseProgram(s.program);
        glUniform1ui(glGetUniformLocation(s.program, "spk_seed"), seed);
        glUniform1i(glGetUniformLocation(s.program, "spk_width"), width);
        glUniform1i(glGetUniformLocation(s.program, "spk_count"), int(inputs.size()));
        glUniform1i(glGetUniformLocation(s.program, "spk_output"), output);
        glViewport(0, 0, width, height);
        glBindVertexArray(s.vao);
        glFinish();
        const auto start = std::chrono::steady_clock::now();
        glDrawArrays(GL_TRIANGLES, 0, 3);
        glFinish();
        if (seconds) *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        glReadPixels(0, 0, width, height, GL_RGBA, GL_FLOAT, rgba.data());
    }
    const GLenum error = glGetError();
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glDeleteFramebuffers(1, &fbo);
    glDeleteRenderbuffers(1, &target);
    glDeleteBuffers(1, &buffer);
    if (!complete) throw GlslError("the RGBA32F framebuffer of the pass is not complete");
    if (error != GL_NO_ERROR) throw GlslError("the pass raised GL error " + std::to_string(error));
    if (output != 0) {
        rgba.resize(inputs.size() * 4);
        return rgba;
    }
    std::vector<float> delta(inputs.size() * 3);
    for (size_t i = 0; i < inputs.size(); ++i)
        for (int k = 0; k < 3; ++k) delta[3 * i + k] = rgba[4 * i + k];
    return delta;
}

}  // namespace sparkle
