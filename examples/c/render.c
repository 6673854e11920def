/* A host engine embedding persona through its C ABI: it creates its own Vulkan instance, device
 * and storage image, has persona render two frames of the built-in avatar into the image
 * synchronised by a timeline semaphore, copies the image back, and writes a PNG.
 * Usage: render OUT.png [SIZE]. With PERSONA_VALIDATION=1 the Khronos validation layer is on
 * and any message it prints fails the run. */
#include "persona.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CHECK_VK(x) do { VkResult r_ = (x); if (r_ != VK_SUCCESS) { fprintf(stderr, "%s failed: %d\n", #x, (int)r_); exit(1); } } while (0)
#define CHECK_P(x) do { PersonaResult r_ = (x); if (r_ != PERSONA_RESULT_OK) { fprintf(stderr, "%s failed (%d): %s\n", #x, (int)r_, persona_last_error()); exit(1); } } while (0)

static int validation_messages = 0;

static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT type,
                                                 const VkDebugUtilsMessengerCallbackDataEXT *data, void *user) {
    (void)type; (void)user;
    if (severity & (VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)) {
        fprintf(stderr, "validation: %s\n", data->pMessage);
        validation_messages++;
    }
    return VK_FALSE;
}

/* PNG writer: stored (uncompressed) deflate blocks, CRC-32 and Adler-32. */
static unsigned long crc_table[256];
static void crc_init(void) {
    for (unsigned long n = 0; n < 256; n++) {
        unsigned long c = n;
        for (int k = 0; k < 8; k++) c = (c & 1) ? 0xedb88320UL ^ (c >> 1) : c >> 1;
        crc_table[n] = c;
    }
}
static unsigned long crc(unsigned long c, const unsigned char *b, size_t n) {
    for (size_t i = 0; i < n; i++) c = crc_table[(c ^ b[i]) & 0xff] ^ (c >> 8);
    return c;
}
static void put32(unsigned char *p, unsigned long v) { p[0] = v >> 24; p[1] = v >> 16; p[2] = v >> 8; p[3] = v; }
static void chunk(FILE *f, const char *type, const unsigned char *data, size_t n) {
    unsigned char h[8];
    put32(h, (unsigned long)n);
    memcpy(h + 4, type, 4);
    fwrite(h, 1, 8, f);
    if (n) fwrite(data, 1, n, f);
    unsigned long c = crc(0xffffffffUL, h + 4, 4);
    c = crc(c, data, n) ^ 0xffffffffUL;
    put32(h, c);
    fwrite(h, 1, 4, f);
}
static int write_png(const char *path, const unsigned char *rgba, unsigned w, unsigned h) {
    size_t row = (size_t)w * 4 + 1, raw_n = row * h;
    unsigned char *raw = malloc(raw_n);
    for (unsigned y = 0; y < h; y++) {
        raw[y * row] = 0;
        memcpy(raw + y * row + 1, rgba + (size_t)y * w * 4, (size_t)w * 4);
    }
    size_t blocks = (raw_n + 65534) / 65535, z_n = 2 + raw_n + blocks * 5 + 4;
    unsigned char *z = malloc(z_n), *p = z;
    *p++ = 0x78; *p++ = 0x01;
    unsigned long a = 1, b = 0;
    for (size_t off = 0; off < raw_n; off += 65535) {
        size_t len = raw_n - off < 65535 ? raw_n - off : 65535;
        *p++ = off + len == raw_n;
        *p++ = len & 0xff; *p++ = len >> 8; *p++ = ~len & 0xff; *p++ = (~len >> 8) & 0xff;
        memcpy(p, raw + off, len);
        p += len;
    }
    for (size_t i = 0; i < raw_n; i++) { a = (a + raw[i]) % 65521; b = (b + a) % 65521; }
    put32(p, (b << 16) | a);
    FILE *f = fopen(path, "wb");
    if (!f) { perror(path); return 1; }
    static const unsigned char sig[8] = {137, 80, 78, 71, 13, 10, 26, 10};
    unsigned char ihdr[13];
    put32(ihdr, w); put32(ihdr + 4, h);
    ihdr[8] = 8; ihdr[9] = 6; ihdr[10] = 0; ihdr[11] = 0; ihdr[12] = 0;
    fwrite(sig, 1, 8, f);
    chunk(f, "IHDR", ihdr, 13);
    chunk(f, "IDAT", z, z_n);
    chunk(f, "IEND", NULL, 0);
    free(raw); free(z);
    return fclose(f) != 0;
}

static uint32_t memory_type(VkPhysicalDevice pd, uint32_t bits, VkMemoryPropertyFlags want) {
    VkPhysicalDeviceMemoryProperties mp;
    vkGetPhysicalDeviceMemoryProperties(pd, &mp);
    for (uint32_t i = 0; i < mp.memoryTypeCount; i++)
        if ((bits & (1u << i)) && (mp.memoryTypes[i].propertyFlags & want) == want) return i;
    fprintf(stderr, "no memory type with flags %x\n", (unsigned)want);
    exit(1);
}

int main(int argc, char **argv) {
    if (argc < 2) { fprintf(stderr, "usage: %s OUT.png [SIZE]\n", argv[0]); return 2; }
    const unsigned W = argc > 2 ? (unsigned)atoi(argv[2]) : 256, H = W;
    const char *v = getenv("PERSONA_VALIDATION");
    int validation = v && strcmp(v, "0") && *v;
    if (persona_abi_version() != PERSONA_ABI_VERSION) { fprintf(stderr, "ABI %u, header %u\n", persona_abi_version(), PERSONA_ABI_VERSION); return 1; }

    /* The host's instance and device, as an engine would make them. */
    VkApplicationInfo app = {VK_STRUCTURE_TYPE_APPLICATION_INFO, NULL, "persona-c-example", 1, "host", 1, VK_API_VERSION_1_2};
    const char *layers[] = {"VK_LAYER_KHRONOS_validation"};
    const char *inst_exts[] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
    VkInstanceCreateInfo ici = {VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
    ici.pApplicationInfo = &app;
    if (validation) { ici.enabledLayerCount = 1; ici.ppEnabledLayerNames = layers; ici.enabledExtensionCount = 1; ici.ppEnabledExtensionNames = inst_exts; }
    VkInstance instance;
    CHECK_VK(vkCreateInstance(&ici, NULL, &instance));
    VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;
    PFN_vkDestroyDebugUtilsMessengerEXT destroy_messenger = NULL;
    if (validation) {
        PFN_vkCreateDebugUtilsMessengerEXT create = (PFN_vkCreateDebugUtilsMessengerEXT)vkGetInstanceProcAddr(instance, "vkCreateDebugUtilsMessengerEXT");
        destroy_messenger = (PFN_vkDestroyDebugUtilsMessengerEXT)vkGetInstanceProcAddr(instance, "vkDestroyDebugUtilsMessengerEXT");
        VkDebugUtilsMessengerCreateInfoEXT mci = {VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
        mci.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
        mci.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT;
        mci.pfnUserCallback = on_message;
        CHECK_VK(create(instance, &mci, NULL, &messenger));
    }
    uint32_t n_pd = 0;
    CHECK_VK(vkEnumeratePhysicalDevices(instance, &n_pd, NULL));
    if (n_pd == 0) { fprintf(stderr, "no Vulkan device (install mesa-vulkan-drivers for lavapipe)\n"); return 1; }
    VkPhysicalDevice pds[16];
    n_pd = n_pd > 16 ? 16 : n_pd;
    CHECK_VK(vkEnumeratePhysicalDevices(instance, &n_pd, pds));
    VkPhysicalDevice pd = VK_NULL_HANDLE;
    for (uint32_t i = 0; i < n_pd && !pd; i++)
        if (persona_check_physical_device(vkGetInstanceProcAddr, instance, pds[i]) == PERSONA_RESULT_OK) pd = pds[i];
    if (!pd) { fprintf(stderr, "no device has what persona needs: %s\n", persona_last_error()); return 1; }
    uint32_t n_qf = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(pd, &n_qf, NULL);
    VkQueueFamilyProperties qfs[16];
    n_qf = n_qf > 16 ? 16 : n_qf;
    vkGetPhysicalDeviceQueueFamilyProperties(pd, &n_qf, qfs);
    uint32_t family = UINT32_MAX;
    for (uint32_t i = 0; i < n_qf && family == UINT32_MAX; i++)
        if (qfs[i].queueFlags & VK_QUEUE_COMPUTE_BIT) family = i;
    const char *dev_exts[8];
    uint32_t n_ext = 0;
    for (const char *e; (e = persona_required_device_extension(n_ext)) && n_ext < 8;) dev_exts[n_ext++] = e;
    float prio = 1.0f;
    VkDeviceQueueCreateInfo qci = {VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO, NULL, 0, family, 1, &prio};
    VkPhysicalDeviceVulkan12Features v12 = {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
    v12.bufferDeviceAddress = VK_TRUE;
    v12.scalarBlockLayout = VK_TRUE;
    v12.timelineSemaphore = VK_TRUE;
    /* Half-precision arithmetic where the device has it (optional: the network's hidden layers
     * run in f16 on a GPU then). */
    VkPhysicalDeviceVulkan12Features has12 = {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
    VkPhysicalDeviceFeatures2 has = {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &has12};
    vkGetPhysicalDeviceFeatures2(pd, &has);
    v12.shaderFloat16 = has12.shaderFloat16;
    VkPhysicalDeviceFeatures core = {0};
    core.shaderInt64 = VK_TRUE;
    VkDeviceCreateInfo dci = {VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO, &v12};
    dci.queueCreateInfoCount = 1; dci.pQueueCreateInfos = &qci;
    dci.enabledExtensionCount = n_ext; dci.ppEnabledExtensionNames = dev_exts;
    dci.pEnabledFeatures = &core;
    VkDevice device;
    CHECK_VK(vkCreateDevice(pd, &dci, NULL, &device));
    VkQueue queue;
    vkGetDeviceQueue(device, family, 0, &queue);

    /* The host's storage image and a buffer to read it back. */
    VkImageCreateInfo imci = {VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO};
    imci.imageType = VK_IMAGE_TYPE_2D; imci.format = VK_FORMAT_R8G8B8A8_UNORM; imci.extent = (VkExtent3D){W, H, 1};
    imci.mipLevels = 1; imci.arrayLayers = 1; imci.samples = VK_SAMPLE_COUNT_1_BIT; imci.tiling = VK_IMAGE_TILING_OPTIMAL;
    imci.usage = VK_IMAGE_USAGE_STORAGE_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT; imci.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
    VkImage image;
    CHECK_VK(vkCreateImage(device, &imci, NULL, &image));
    VkMemoryRequirements mr;
    vkGetImageMemoryRequirements(device, image, &mr);
    VkMemoryAllocateInfo mai = {VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, NULL, mr.size, memory_type(pd, mr.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT)};
    VkDeviceMemory image_mem;
    CHECK_VK(vkAllocateMemory(device, &mai, NULL, &image_mem));
    CHECK_VK(vkBindImageMemory(device, image, image_mem, 0));
    VkImageViewCreateInfo vci = {VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
    vci.image = image; vci.viewType = VK_IMAGE_VIEW_TYPE_2D; vci.format = VK_FORMAT_R8G8B8A8_UNORM;
    vci.subresourceRange = (VkImageSubresourceRange){VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    VkImageView view;
    CHECK_VK(vkCreateImageView(device, &vci, NULL, &view));
    VkBufferCreateInfo bci = {VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bci.size = (VkDeviceSize)W * H * 4; bci.usage = VK_BUFFER_USAGE_TRANSFER_DST_BIT;
    VkBuffer readback;
    CHECK_VK(vkCreateBuffer(device, &bci, NULL, &readback));
    vkGetBufferMemoryRequirements(device, readback, &mr);
    mai.allocationSize = mr.size;
    mai.memoryTypeIndex = memory_type(pd, mr.memoryTypeBits, VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    VkDeviceMemory readback_mem;
    CHECK_VK(vkAllocateMemory(device, &mai, NULL, &readback_mem));
    CHECK_VK(vkBindBufferMemory(device, readback, readback_mem, 0));
    VkSemaphoreTypeCreateInfo stci = {VK_STRUCTURE_TYPE_SEMAPHORE_TYPE_CREATE_INFO, NULL, VK_SEMAPHORE_TYPE_TIMELINE, 0};
    VkSemaphoreCreateInfo sci = {VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO, &stci};
    VkSemaphore timeline;
    CHECK_VK(vkCreateSemaphore(device, &sci, NULL, &timeline));

    /* persona on the host's device: two frames of the dance into the image, one after the other
     * on the timeline (frame 2 waits for frame 1's value). */
    PersonaVulkanHost host = {vkGetInstanceProcAddr, instance, pd, device, family, queue, 0, v12.shaderFloat16};
    PersonaContext *ctx;
    CHECK_P(persona_context_create_vulkan(&host, &ctx));
    PersonaAvatar *avatar;
    CHECK_P(persona_avatar_create_builtin(ctx, &avatar));
    PersonaCamera cam;
    CHECK_P(persona_camera_orbit(W, H, 0.6f, &cam));
    CHECK_P(persona_avatar_set_camera(avatar, &cam));
    /* The image starts undefined and is left ready for the host's copy. */
    PersonaImageTarget target = {image, view, VK_FORMAT_R8G8B8A8_UNORM, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, W, H};
    for (uint64_t f = 1; f <= 2; f++) {
        CHECK_P(persona_avatar_set_motion_frame(avatar, "dance", (uint32_t)(4 * f), 36));
        PersonaSync sync = {f > 1 ? timeline : VK_NULL_HANDLE, f - 1, timeline, f};
        CHECK_P(persona_render_to_image(avatar, &target, &sync));
        target.layout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL; /* where the first frame left it */
    }

    /* The host's own work after persona's: copy the image, waiting on the GPU for value 2. */
    VkCommandPoolCreateInfo pci = {VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO, NULL, 0, family};
    VkCommandPool pool;
    CHECK_VK(vkCreateCommandPool(device, &pci, NULL, &pool));
    VkCommandBufferAllocateInfo cai = {VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO, NULL, pool, VK_COMMAND_BUFFER_LEVEL_PRIMARY, 1};
    VkCommandBuffer cmd;
    CHECK_VK(vkAllocateCommandBuffers(device, &cai, &cmd));
    VkCommandBufferBeginInfo cbi = {VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO, NULL, VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
    CHECK_VK(vkBeginCommandBuffer(cmd, &cbi));
    VkBufferImageCopy region = {0, 0, 0, {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1}, {0, 0, 0}, {W, H, 1}};
    vkCmdCopyImageToBuffer(cmd, image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, readback, 1, &region);
    CHECK_VK(vkEndCommandBuffer(cmd));
    uint64_t wait_value = 2, signal_value = 3;
    VkTimelineSemaphoreSubmitInfo tsi = {VK_STRUCTURE_TYPE_TIMELINE_SEMAPHORE_SUBMIT_INFO, NULL, 1, &wait_value, 1, &signal_value};
    VkPipelineStageFlags stage = VK_PIPELINE_STAGE_TRANSFER_BIT;
    VkSubmitInfo si = {VK_STRUCTURE_TYPE_SUBMIT_INFO, &tsi, 1, &timeline, &stage, 1, &cmd, 1, &timeline};
    CHECK_VK(vkQueueSubmit(queue, 1, &si, VK_NULL_HANDLE));
    VkSemaphoreWaitInfo swi = {VK_STRUCTURE_TYPE_SEMAPHORE_WAIT_INFO, NULL, 0, 1, &timeline, &signal_value};
    CHECK_VK(vkWaitSemaphores(device, &swi, UINT64_MAX));

    CHECK_P(persona_avatar_wait(avatar));
    unsigned long long overflowed = persona_avatar_overflowed_frames(avatar);
    unsigned char *pixels;
    CHECK_VK(vkMapMemory(device, readback_mem, 0, VK_WHOLE_SIZE, 0, (void **)&pixels));
    size_t covered = 0;
    for (size_t i = 0; i < (size_t)W * H; i++) covered += pixels[4 * i + 3] > 128;
    int bad = write_png(argv[1], (crc_init(), pixels), W, H);
    vkUnmapMemory(device, readback_mem);
    printf("%s: %ux%u, the avatar (%u Gaussians) covers %.1f%% of the image; %llu overflowed frames\n", argv[1], W, H,
           persona_avatar_gaussian_count(avatar), 100.0 * covered / ((double)W * H), overflowed);

    persona_avatar_destroy(avatar);
    persona_context_destroy(ctx);
    vkDestroyCommandPool(device, pool, NULL);
    vkDestroySemaphore(device, timeline, NULL);
    vkDestroyBuffer(device, readback, NULL);
    vkFreeMemory(device, readback_mem, NULL);
    vkDestroyImageView(device, view, NULL);
    vkDestroyImage(device, image, NULL);
    vkFreeMemory(device, image_mem, NULL);
    vkDestroyDevice(device, NULL);
    if (messenger) destroy_messenger(instance, messenger, NULL);
    vkDestroyInstance(instance, NULL);
    if (bad) return 1;
    if (overflowed != 0) { fprintf(stderr, "a frame overflowed\n"); return 1; }
    if (covered < (size_t)W * H / 50) { fprintf(stderr, "the avatar covers almost nothing: %zu pixels\n", covered); return 1; }
    if (validation_messages) { fprintf(stderr, "%d validation messages\n", validation_messages); return 1; }
    return 0;
}
