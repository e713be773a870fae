// The sample table of the impostor programs (texels per record, see crowd_gpu.SAMPLE_TEXELS):
// 0-3 corners, 4 uv rect, 5 (plane normal, page), 6 (mirrored, plane depth), 7 corner depths,
// then per texture level k >= 1: 6 + 2k its uv rect, 7 + 2k (its page, -, -, -).
uniform sampler2D samples;
vec4 rect_of(int record, int level) {
    return level == 0 ? texelFetch(samples, ivec2(4, record), 0) : texelFetch(samples, ivec2(6 + 2 * level, record), 0);
}
float page_of(int record, int level) {
    return level == 0 ? texelFetch(samples, ivec2(5, record), 0).w : texelFetch(samples, ivec2(7 + 2 * level, record), 0).x;
}
