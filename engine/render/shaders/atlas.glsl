// The atlas pages as their format stores them (engine/render/atlas_formats.py): region + 1 in albedo alpha
// (0: empty) as round(alpha * region_scale), or in a page of its own (separate_ids, BC7 colour pages).
uniform sampler2DArray albedo_pages;   // every texture level's pages (crowd_gpu.CrowdGPU.load_pages)
uniform sampler2DArray id_pages;       // separate_ids: region + 1 per texel, R8
uniform float region_scale;
uniform bool separate_ids;
vec4 albedo_at(vec3 p) {
    // base colour and the id channel (0: nothing shown) of the texel at p (uv, layer)
    vec4 albedo = texture(albedo_pages, p);
    if (separate_ids) albedo.a = texture(id_pages, p).r;
    return albedo;
}
int region_of(float id) {
    return int(id * region_scale + 0.5) - 1;
}
