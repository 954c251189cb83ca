//! The only module that speaks Vulkan: device choice, buffers, compute
//! kernels from SPIR-V, dispatch with GPU timestamps, validation.
//!
//! Everything above this module sees `Gpu`, `Buffer` and `Kernel`, and a
//! dispatch is one call: kernel, buffers in binding order, push constants,
//! and how many invocations to run.

pub mod shader;

use anyhow::{anyhow, bail, Context as _, Result};
use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Invocations per workgroup of every pipecast kernel (`@workgroup_size(64)`).
pub const WORKGROUP: u32 = 64;

/// Facts about one Vulkan device, as `pipecast devices` prints them.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub kind: &'static str,
    pub driver: String,
    pub api: String,
    pub max_storage_buffer_range: u64,
    pub max_allocation: u64,
    pub device_local_heap: u64,
    pub max_workgroup_count: u32,
    pub timestamps: bool,
}

/// Options for opening a device.
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Case-insensitive substring of the device name; the best device otherwise.
    pub device: Option<String>,
    /// Enable `VK_LAYER_KHRONOS_validation` and count its errors.
    pub validation: bool,
    /// Treat device buffers as not host visible, so uploads and readbacks
    /// go through staging copies as on a discrete GPU (for testing that
    /// path on devices whose memory is all host visible).
    pub staged: bool,
}

/// What the validation layer reported.
#[derive(Default)]
struct ValidationLog {
    errors: AtomicUsize,
    messages: Mutex<Vec<String>>,
}

/// Where a buffer's memory should live.
#[derive(Clone, Copy)]
enum Placement {
    /// Read and written by kernels; uploaded once.
    Device,
    /// Written by kernels, read by the host after each dispatch.
    Readback,
    /// A host-side copy for transfers to and from device-only memory.
    Staging,
}

/// A storage buffer and its memory.
/// Freed when dropped; drop every buffer before its `Gpu`.
pub struct Buffer {
    device: ash::Device,
    live: Arc<AtomicU64>,
    buffer: vk::Buffer,
    memory: vk::DeviceMemory,
    size: u64,
    allocated: u64,
    /// Mapped pointer when the memory is host visible.
    mapped: Option<*mut u8>,
}

impl Buffer {
    /// Size in bytes, as requested.
    pub fn size(&self) -> u64 {
        self.size
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: every submission is waited for, so the GPU no longer uses the buffer.
        unsafe {
            self.device.destroy_buffer(self.buffer, None);
            self.device.free_memory(self.memory, None);
        }
        self.live.fetch_sub(self.allocated, Ordering::SeqCst);
    }
}

/// A compute pipeline with its binding layout and one reusable descriptor
/// set. Freed when dropped; drop every kernel before its `Gpu`.
pub struct Kernel {
    device: ash::Device,
    name: String,
    pipeline: vk::Pipeline,
    layout: vk::PipelineLayout,
    set_layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
    set: vk::DescriptorSet,
    bindings: u32,
    push_size: u32,
}

/// An open device with one compute queue.
pub struct Gpu {
    _entry: ash::Entry,
    instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    log: Arc<ValidationLog>,
    device: ash::Device,
    queue: vk::Queue,
    command_pool: vk::CommandPool,
    command_buffer: vk::CommandBuffer,
    fence: vk::Fence,
    query_pool: Option<vk::QueryPool>,
    timestamp_period: f64,
    memory: vk::PhysicalDeviceMemoryProperties,
    pub info: DeviceInfo,
    live_bytes: Arc<AtomicU64>,
    peak_bytes: AtomicU64,
    staged: bool,
}

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    let log = &*(user as *const ValidationLog);
    let message = if data.is_null() || (*data).p_message.is_null() {
        String::from("(no message)")
    } else {
        CStr::from_ptr((*data).p_message).to_string_lossy().into_owned()
    };
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        log.errors.fetch_add(1, Ordering::SeqCst);
        eprintln!("pipecast: Vulkan validation error: {message}");
        if let Ok(mut m) = log.messages.lock() {
            m.push(message);
        }
    } else {
        eprintln!("pipecast: Vulkan validation warning: {message}");
    }
    vk::FALSE
}

fn kind_name(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

fn kind_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

fn load_entry() -> Result<ash::Entry> {
    // SAFETY: loading the system Vulkan loader; its symbols are only used
    // through ash's typed wrappers.
    unsafe { ash::Entry::load() }.map_err(|e| {
        anyhow!("cannot load the Vulkan loader (libvulkan.so.1): {e}; install libvulkan1 and a driver such as mesa-vulkan-drivers")
    })
}

fn c_chars(raw: &[std::ffi::c_char]) -> String {
    let bytes: Vec<u8> = raw.iter().take_while(|&&c| c != 0).map(|&c| c as u8).collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Queue family with compute, preferring one without graphics.
fn compute_family(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Option<(u32, u32)> {
    // SAFETY: pd is a handle enumerated from this instance.
    let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
    let mut best: Option<(u32, u32, bool)> = None;
    for (i, f) in families.iter().enumerate() {
        if !f.queue_flags.contains(vk::QueueFlags::COMPUTE) {
            continue;
        }
        let dedicated = !f.queue_flags.contains(vk::QueueFlags::GRAPHICS);
        if best.is_none_or(|b| dedicated && !b.2) {
            best = Some((i as u32, f.timestamp_valid_bits, dedicated));
        }
    }
    best.map(|b| (b.0, b.1))
}

fn describe(instance: &ash::Instance, pd: vk::PhysicalDevice, index: usize) -> DeviceInfo {
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let mut maint3 = vk::PhysicalDeviceMaintenance3Properties::default();
    let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver).push_next(&mut maint3);
    // SAFETY: pd is a handle enumerated from this instance; the chain is valid.
    unsafe { instance.get_physical_device_properties2(pd, &mut props2) };
    let p = props2.properties;
    // SAFETY: as above.
    let mem = unsafe { instance.get_physical_device_memory_properties(pd) };
    let device_local_heap = mem.memory_heaps[..mem.memory_heap_count as usize]
        .iter()
        .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
        .map(|h| h.size)
        .max()
        .unwrap_or(0);
    let timestamps = compute_family(instance, pd).is_some_and(|f| f.1 > 0);
    let v = p.api_version;
    DeviceInfo {
        index,
        name: c_chars(&p.device_name),
        kind: kind_name(p.device_type),
        driver: format!("{} {}", c_chars(&driver.driver_name), c_chars(&driver.driver_info)).trim().to_string(),
        api: format!("{}.{}.{}", vk::api_version_major(v), vk::api_version_minor(v), vk::api_version_patch(v)),
        max_storage_buffer_range: p.limits.max_storage_buffer_range as u64,
        max_allocation: maint3.max_memory_allocation_size,
        device_local_heap,
        max_workgroup_count: p.limits.max_compute_work_group_count[0].min(p.limits.max_compute_work_group_count[1]),
        timestamps,
    }
}

fn create_instance(entry: &ash::Entry, validation: bool) -> Result<ash::Instance> {
    let app = vk::ApplicationInfo::default()
        .application_name(c"pipecast")
        .engine_name(c"pipecast")
        .api_version(vk::API_VERSION_1_2);
    let layers = [VALIDATION_LAYER.as_ptr()];
    let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
    let mut info = vk::InstanceCreateInfo::default().application_info(&app);
    if validation {
        // SAFETY: plain enumeration call.
        let available = unsafe { entry.enumerate_instance_layer_properties() }?;
        if !available.iter().any(|l| c_chars(&l.layer_name) == "VK_LAYER_KHRONOS_validation") {
            bail!("validation was requested but VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)");
        }
        info = info.enabled_layer_names(&layers).enabled_extension_names(&extensions);
    }
    // SAFETY: info and everything it points to outlive the call.
    unsafe { entry.create_instance(&info, None) }.context("vkCreateInstance failed")
}

/// Lists every Vulkan device, in the order `--device` and the default choice see them.
pub fn list_devices() -> Result<Vec<DeviceInfo>> {
    let entry = load_entry()?;
    let instance = create_instance(&entry, false)?;
    // SAFETY: the instance is valid until destroyed below.
    let pds = unsafe { instance.enumerate_physical_devices() };
    let infos = pds.map(|pds| pds.iter().enumerate().map(|(i, &pd)| describe(&instance, pd, i)).collect());
    // SAFETY: nothing created from the instance remains.
    unsafe { instance.destroy_instance(None) };
    Ok(infos?)
}

impl Gpu {
    /// Opens the chosen device: `options.device` as a name substring, else
    /// the first discrete GPU, then integrated, virtual and CPU devices.
    pub fn new(options: &GpuOptions) -> Result<Gpu> {
        let entry = load_entry()?;
        let instance = create_instance(&entry, options.validation)?;
        let log = Arc::new(ValidationLog::default());
        let debug = if options.validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &instance);
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(debug_callback))
                .user_data(Arc::as_ptr(&log) as *mut c_void);
            // SAFETY: the log outlives the messenger (both dropped in Drop, messenger first).
            let messenger = unsafe { loader.create_debug_utils_messenger(&info, None) }?;
            Some((loader, messenger))
        } else {
            None
        };
        // SAFETY: the instance is valid.
        let pds = unsafe { instance.enumerate_physical_devices() }.context("cannot enumerate Vulkan devices")?;
        let mut candidates: Vec<(vk::PhysicalDevice, DeviceInfo, u32)> = pds
            .iter()
            .enumerate()
            .filter(|(_, &pd)| compute_family(&instance, pd).is_some())
            .map(|(i, &pd)| {
                // SAFETY: enumerated handle.
                let t = unsafe { instance.get_physical_device_properties(pd) }.device_type;
                (pd, describe(&instance, pd, i), kind_rank(t))
            })
            .collect();
        if candidates.is_empty() {
            bail!("no Vulkan device with a compute queue was found (install mesa-vulkan-drivers for lavapipe)");
        }
        if let Some(want) = &options.device {
            let w = want.to_lowercase();
            let names: Vec<String> = candidates.iter().map(|c| c.1.name.clone()).collect();
            candidates.retain(|c| c.1.name.to_lowercase().contains(&w));
            if candidates.is_empty() {
                bail!("no Vulkan device matches --device '{want}'; devices: {}", names.join(", "));
            }
        }
        candidates.sort_by_key(|c| (c.2, c.1.index));
        let (pd, info, _) = candidates.swap_remove(0);
        let (family, ts_bits) = compute_family(&instance, pd).expect("filtered above");
        let priorities = [1.0f32];
        let queue_info =
            [vk::DeviceQueueCreateInfo::default().queue_family_index(family).queue_priorities(&priorities)];
        let device_info = vk::DeviceCreateInfo::default().queue_create_infos(&queue_info);
        // SAFETY: pd belongs to the instance; create info is valid for the call.
        let device = unsafe { instance.create_device(pd, &device_info, None) }
            .with_context(|| format!("cannot open Vulkan device '{}'", info.name))?;
        // SAFETY: the device was created with this queue family and one queue.
        let queue = unsafe { device.get_device_queue(family, 0) };
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: valid device and create infos throughout.
        let command_pool = unsafe { device.create_command_pool(&pool_info, None) }?;
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(command_pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: as above.
        let command_buffer = unsafe { device.allocate_command_buffers(&alloc) }?[0];
        // SAFETY: as above.
        let fence = unsafe { device.create_fence(&vk::FenceCreateInfo::default(), None) }?;
        let query_pool = if ts_bits > 0 {
            let qi = vk::QueryPoolCreateInfo::default().query_type(vk::QueryType::TIMESTAMP).query_count(2);
            // SAFETY: as above.
            Some(unsafe { device.create_query_pool(&qi, None) }?)
        } else {
            None
        };
        // SAFETY: enumerated handle.
        let props = unsafe { instance.get_physical_device_properties(pd) };
        // SAFETY: enumerated handle.
        let memory = unsafe { instance.get_physical_device_memory_properties(pd) };
        Ok(Gpu {
            _entry: entry,
            instance,
            debug,
            log,
            device,
            queue,
            command_pool,
            command_buffer,
            fence,
            query_pool,
            timestamp_period: props.limits.timestamp_period as f64,
            memory,
            info,
            live_bytes: Arc::new(AtomicU64::new(0)),
            peak_bytes: AtomicU64::new(0),
            staged: options.staged,
        })
    }

    /// Validation errors reported so far (0 when validation is off).
    pub fn validation_errors(&self) -> usize {
        self.log.errors.load(Ordering::SeqCst)
    }

    /// The validation layer's error messages so far.
    pub fn validation_messages(&self) -> Vec<String> {
        self.log.messages.lock().map(|m| m.clone()).unwrap_or_default()
    }

    /// The most device memory pipecast's buffers held at once, in bytes.
    /// Starts a new peak-memory measurement from the memory in use now.
    pub fn reset_peak_memory(&self) {
        self.peak_bytes.store(self.live_bytes.load(Ordering::SeqCst), Ordering::SeqCst);
    }

    pub fn peak_memory(&self) -> u64 {
        self.peak_bytes.load(Ordering::SeqCst)
    }

    fn memory_type(&self, bits: u32, want: vk::MemoryPropertyFlags) -> Option<u32> {
        (0..self.memory.memory_type_count)
            .find(|&i| bits & (1 << i) != 0 && self.memory.memory_types[i as usize].property_flags.contains(want))
    }

    /// A storage buffer of `size` bytes in device memory, zero-initialised,
    /// checked against the device's binding and allocation limits.
    pub fn buffer(&self, size: u64, what: &str) -> Result<Buffer> {
        self.storage_buffer(size, Placement::Device, what)
    }

    /// A storage buffer that the host reads after every dispatch: host-cached
    /// memory where the device has it, so reads are neither uncached nor
    /// staged through a copy.
    pub fn readback_buffer(&self, size: u64, what: &str) -> Result<Buffer> {
        self.storage_buffer(size, Placement::Readback, what)
    }

    fn storage_buffer(&self, size: u64, placement: Placement, what: &str) -> Result<Buffer> {
        let size = size.max(16);
        if size > self.info.max_storage_buffer_range {
            bail!(
                "{what} needs {size} bytes in one binding, more than this device's maxStorageBufferRange ({} bytes)",
                self.info.max_storage_buffer_range
            );
        }
        self.raw_buffer(
            size,
            vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::TRANSFER_SRC
                | vk::BufferUsageFlags::TRANSFER_DST,
            placement,
            what,
        )
    }

    fn raw_buffer(&self, size: u64, usage: vk::BufferUsageFlags, placement: Placement, what: &str) -> Result<Buffer> {
        if size > self.info.max_allocation {
            bail!(
                "{what} needs {size} bytes, more than this device's maxMemoryAllocationSize ({})",
                self.info.max_allocation
            );
        }
        let info = vk::BufferCreateInfo::default().size(size).usage(usage).sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid device and create info.
        let buffer = unsafe { self.device.create_buffer(&info, None) }?;
        // SAFETY: the buffer was just created on this device.
        let req = unsafe { self.device.get_buffer_memory_requirements(buffer) };
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let local = vk::MemoryPropertyFlags::DEVICE_LOCAL;
        let cached = host | vk::MemoryPropertyFlags::HOST_CACHED;
        let preferences: &[vk::MemoryPropertyFlags] = match placement {
            Placement::Device => &[local | host, local],
            Placement::Readback => &[cached, host],
            Placement::Staging => &[host],
        };
        let ty = preferences
            .iter()
            .find_map(|&want| self.memory_type(req.memory_type_bits, want))
            .or_else(|| self.memory_type(req.memory_type_bits, vk::MemoryPropertyFlags::empty()))
            .ok_or_else(|| anyhow!("no memory type for {what}"))?;
        let alloc = vk::MemoryAllocateInfo::default().allocation_size(req.size).memory_type_index(ty);
        // SAFETY: valid allocate info.
        let memory = match unsafe { self.device.allocate_memory(&alloc, None) } {
            Ok(m) => m,
            Err(e) => {
                // SAFETY: the buffer is unused.
                unsafe { self.device.destroy_buffer(buffer, None) };
                bail!("cannot allocate {} bytes of device memory for {what}: {e}", req.size);
            }
        };
        // SAFETY: memory type matches the buffer's requirements; offset 0.
        unsafe { self.device.bind_buffer_memory(buffer, memory, 0) }?;
        let flags = self.memory.memory_types[ty as usize].property_flags;
        let staged = self.staged && matches!(placement, Placement::Device | Placement::Readback);
        let mapped = if flags.contains(host) && !staged {
            // SAFETY: host-visible memory, mapped whole, once.
            let p =
                unsafe { self.device.map_memory(memory, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty()) }? as *mut u8;
            // SAFETY: the mapping covers `size` bytes.
            unsafe { std::ptr::write_bytes(p, 0, size as usize) };
            Some(p)
        } else {
            None
        };
        let live = self.live_bytes.fetch_add(req.size, Ordering::SeqCst) + req.size;
        self.peak_bytes.fetch_max(live, Ordering::SeqCst);
        let b = Buffer {
            device: self.device.clone(),
            live: self.live_bytes.clone(),
            buffer,
            memory,
            size,
            allocated: req.size,
            mapped,
        };
        if mapped.is_none() {
            self.zero(&b)?;
        }
        Ok(b)
    }

    /// Sets every byte of `b` to zero on the device.
    pub fn zero(&self, b: &Buffer) -> Result<()> {
        self.submit(|cb| {
            // SAFETY: the buffer is live and was created with TRANSFER_DST.
            unsafe { self.device.cmd_fill_buffer(cb, b.buffer, 0, vk::WHOLE_SIZE, 0) }
        })?;
        Ok(())
    }

    /// A storage buffer holding `data`.
    pub fn buffer_with<T: bytemuck::Pod>(&self, data: &[T], what: &str) -> Result<Buffer> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let b = self.buffer(bytes.len() as u64, what)?;
        self.upload(&b, bytes)?;
        Ok(b)
    }

    /// Writes `data` at the start of `b`.
    pub fn upload(&self, b: &Buffer, data: &[u8]) -> Result<()> {
        assert!(data.len() as u64 <= b.size, "upload larger than its buffer");
        if let Some(p) = b.mapped {
            // SAFETY: the mapping covers b.size bytes and no submission is in flight.
            unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), p, data.len()) };
            return Ok(());
        }
        let staging = self.raw_buffer(
            data.len() as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            Placement::Staging,
            "a staging buffer",
        )?;
        let p = staging.mapped.ok_or_else(|| anyhow!("staging memory is not host visible"))?;
        // SAFETY: as above, for the staging mapping.
        unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), p, data.len()) };
        let region = vk::BufferCopy::default().size(data.len() as u64);
        let result = self.submit(|cb| {
            // SAFETY: both buffers are live and large enough.
            unsafe { self.device.cmd_copy_buffer(cb, staging.buffer, b.buffer, &[region]) }
        });
        result.map(|_| ())
    }

    /// Reads the whole of `b` as a vector of `T` (one copy, through a
    /// staging buffer when `b` is not host visible).
    pub fn download_as<T: bytemuck::Pod>(&self, b: &Buffer) -> Result<Vec<T>> {
        let mut out = vec![T::zeroed(); b.size as usize / std::mem::size_of::<T>()];
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
        if let Some(p) = b.mapped {
            // SAFETY: the mapping covers b.size >= bytes.len() bytes and the GPU is idle.
            unsafe { std::ptr::copy_nonoverlapping(p, bytes.as_mut_ptr(), bytes.len()) };
            return Ok(out);
        }
        let staging =
            self.raw_buffer(b.size, vk::BufferUsageFlags::TRANSFER_DST, Placement::Staging, "a staging buffer")?;
        let region = vk::BufferCopy::default().size(b.size);
        self.submit(|cb| {
            // SAFETY: both buffers are live and large enough.
            unsafe { self.device.cmd_copy_buffer(cb, b.buffer, staging.buffer, &[region]) }
        })?;
        let p = staging.mapped.ok_or_else(|| anyhow!("staging memory is not host visible"))?;
        // SAFETY: the copy has completed (submit waits on its fence).
        unsafe { std::ptr::copy_nonoverlapping(p, bytes.as_mut_ptr(), bytes.len()) };
        Ok(out)
    }

    /// A compute kernel with `bindings` storage buffers at bindings 0.. and
    /// `push_size` bytes of push constants.
    pub fn kernel(&self, name: &str, spirv: &[u32], bindings: u32, push_size: u32) -> Result<Kernel> {
        let d = &self.device;
        // SAFETY: every create call below gets valid infos that outlive it.
        unsafe {
            let module = d.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(spirv), None)?;
            let layout_bindings: Vec<_> = (0..bindings)
                .map(|i| {
                    vk::DescriptorSetLayoutBinding::default()
                        .binding(i)
                        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                        .descriptor_count(1)
                        .stage_flags(vk::ShaderStageFlags::COMPUTE)
                })
                .collect();
            let set_layout = d.create_descriptor_set_layout(
                &vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings),
                None,
            )?;
            let ranges = [vk::PushConstantRange::default().stage_flags(vk::ShaderStageFlags::COMPUTE).size(push_size)];
            let set_layouts = [set_layout];
            let mut layout_info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
            if push_size > 0 {
                layout_info = layout_info.push_constant_ranges(&ranges);
            }
            let layout = d.create_pipeline_layout(&layout_info, None)?;
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(c"main");
            let info = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(layout)];
            let pipeline = d
                .create_compute_pipelines(vk::PipelineCache::null(), &info, None)
                .map_err(|(_, e)| anyhow!("cannot create the {name} pipeline: {e}"))?[0];
            d.destroy_shader_module(module, None);
            let sizes = [vk::DescriptorPoolSize::default()
                .ty(vk::DescriptorType::STORAGE_BUFFER)
                .descriptor_count(bindings.max(1))];
            let pool = d.create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default().max_sets(1).pool_sizes(&sizes),
                None,
            )?;
            let set = d.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default().descriptor_pool(pool).set_layouts(&set_layouts),
            )?[0];
            Ok(Kernel {
                device: d.clone(),
                name: name.to_string(),
                pipeline,
                layout,
                set_layout,
                pool,
                set,
                bindings,
                push_size,
            })
        }
    }

    /// Runs `invocations` invocations of `kernel` over `buffers` (in binding
    /// order) in one submission and waits for it. Returns the GPU time in
    /// seconds (wall time when the queue has no timestamps).
    pub fn dispatch(&self, kernel: &Kernel, buffers: &[&Buffer], push: &[u8], invocations: u32) -> Result<f64> {
        assert_eq!(buffers.len() as u32, kernel.bindings, "kernel {} binding count", kernel.name);
        assert_eq!(push.len() as u32, kernel.push_size, "kernel {} push-constant size", kernel.name);
        let infos: Vec<[vk::DescriptorBufferInfo; 1]> = buffers
            .iter()
            .map(|b| [vk::DescriptorBufferInfo::default().buffer(b.buffer).offset(0).range(b.size)])
            .collect();
        let writes: Vec<_> = infos
            .iter()
            .enumerate()
            .map(|(i, info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(kernel.set)
                    .dst_binding(i as u32)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .buffer_info(info)
            })
            .collect();
        // SAFETY: the set is not in use by the GPU (every submission is waited for).
        unsafe { self.device.update_descriptor_sets(&writes, &[]) };
        let groups = invocations.div_ceil(WORKGROUP).max(1);
        let max = self.info.max_workgroup_count.max(1);
        let (gx, gy) = if groups <= max { (groups, 1) } else { (max, groups.div_ceil(max)) };
        if gy > max {
            bail!("{invocations} invocations exceed this device's workgroup limits");
        }
        self.submit(|cb| {
            // SAFETY: recording into the command buffer submit() began.
            unsafe {
                self.device.cmd_bind_pipeline(cb, vk::PipelineBindPoint::COMPUTE, kernel.pipeline);
                self.device.cmd_bind_descriptor_sets(
                    cb,
                    vk::PipelineBindPoint::COMPUTE,
                    kernel.layout,
                    0,
                    &[kernel.set],
                    &[],
                );
                if !push.is_empty() {
                    self.device.cmd_push_constants(cb, kernel.layout, vk::ShaderStageFlags::COMPUTE, 0, push);
                }
                self.device.cmd_dispatch(cb, gx, gy, 1);
            }
        })
        .with_context(|| format!("kernel {} failed", kernel.name))
    }

    /// Records one command buffer with `record`, bracketed by timestamps,
    /// submits it and waits. Returns GPU seconds.
    fn submit(&self, record: impl FnOnce(vk::CommandBuffer)) -> Result<f64> {
        let d = &self.device;
        let cb = self.command_buffer;
        let start = std::time::Instant::now();
        // SAFETY: the command buffer is idle (the previous submission was waited for).
        unsafe {
            d.begin_command_buffer(
                cb,
                &vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )?;
            if let Some(q) = self.query_pool {
                d.cmd_reset_query_pool(cb, q, 0, 2);
                d.cmd_write_timestamp(cb, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
            }
            record(cb);
            let barrier = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::HOST_READ | vk::AccessFlags::SHADER_READ);
            d.cmd_pipeline_barrier(
                cb,
                vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::HOST | vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::DependencyFlags::empty(),
                &[barrier],
                &[],
                &[],
            );
            if let Some(q) = self.query_pool {
                d.cmd_write_timestamp(cb, vk::PipelineStageFlags::BOTTOM_OF_PIPE, q, 1);
            }
            d.end_command_buffer(cb)?;
            let cbs = [cb];
            let submit = [vk::SubmitInfo::default().command_buffers(&cbs)];
            d.queue_submit(self.queue, &submit, self.fence).map_err(|e| device_error(e, "vkQueueSubmit"))?;
            d.wait_for_fences(&[self.fence], true, u64::MAX).map_err(|e| device_error(e, "waiting for the GPU"))?;
            d.reset_fences(&[self.fence])?;
            if let Some(q) = self.query_pool {
                let mut ts = [0u64; 2];
                d.get_query_pool_results(q, 0, &mut ts, vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT)?;
                return Ok(ts[1].wrapping_sub(ts[0]) as f64 * self.timestamp_period * 1e-9);
            }
        }
        Ok(start.elapsed().as_secs_f64())
    }
}

fn device_error(e: vk::Result, what: &str) -> anyhow::Error {
    match e {
        vk::Result::ERROR_DEVICE_LOST => {
            anyhow!("{what}: the Vulkan device was lost (driver reset or crash)")
        }
        vk::Result::ERROR_OUT_OF_DEVICE_MEMORY => anyhow!("{what}: out of device memory"),
        vk::Result::ERROR_OUT_OF_HOST_MEMORY => anyhow!("{what}: out of host memory"),
        e => anyhow!("{what}: {e}"),
    }
}

impl Drop for Kernel {
    fn drop(&mut self) {
        // SAFETY: the GPU is idle; the objects belong to this device.
        unsafe {
            self.device.destroy_pipeline(self.pipeline, None);
            self.device.destroy_pipeline_layout(self.layout, None);
            self.device.destroy_descriptor_pool(self.pool, None);
            self.device.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: destroying in reverse order of creation after the device is idle.
        unsafe {
            let _ = self.device.device_wait_idle();
            if let Some(q) = self.query_pool {
                self.device.destroy_query_pool(q, None);
            }
            self.device.destroy_fence(self.fence, None);
            self.device.destroy_command_pool(self.command_pool, None);
            self.device.destroy_device(None);
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}
