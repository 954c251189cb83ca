//! The only module that speaks Vulkan: device choice, buffers, compute
//! kernels from SPIR-V, dispatch with GPU timestamps, validation.
//!
//! Everything above this module sees `Gpu`, `Buffer`, `Kernel` and
//! `Recording`: a kernel is made from a compiled entry point (its bindings
//! as naga reflected them), and `Gpu::record` puts any number of dispatches
//! (buffers bound by name), fills and writes into one submission, with a
//! barrier after each and its GPU time counted towards a named pass.

pub mod shader;

use shader::Spirv;

use anyhow::{anyhow, bail, Context as _, Result};
use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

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

    /// Whether the host reads and writes it in place (`Gpu::download_as`
    /// and `Gpu::upload` then need no staging buffer).
    pub fn is_mapped(&self) -> bool {
        self.mapped.is_some()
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

/// A compute pipeline with its binding layout: the storage buffers its entry
/// point uses, by name. Freed when dropped; drop every kernel before its `Gpu`.
pub struct Kernel {
    device: ash::Device,
    name: String,
    pipeline: vk::Pipeline,
    layout: vk::PipelineLayout,
    set_layout: vk::DescriptorSetLayout,
    /// (name, binding number) of each storage buffer it uses.
    bindings: Vec<(String, u32)>,
    push_size: u32,
    workgroup_size: u32,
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
    recorder: Mutex<RecorderState>,
    fence: vk::Fence,
    /// The queue writes timestamps.
    timestamps: bool,
    timestamp_period: f64,
    submissions: AtomicU64,
    dispatches: AtomicU64,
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
            recorder: Mutex::new(RecorderState {
                command_buffer,
                query_pools: Vec::new(),
                descriptor_pools: Vec::new(),
                next_pool: 0,
            }),
            fence,
            timestamps: ts_bits > 0,
            submissions: AtomicU64::new(0),
            dispatches: AtomicU64::new(0),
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
        self.record(|r| {
            r.zero(b);
            Ok(())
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

    /// A compute pipeline for a compiled entry point; its layout is the
    /// storage buffers the entry point uses, as naga reflected them.
    pub fn kernel(&self, spirv: &Spirv) -> Result<Kernel> {
        let d = &self.device;
        if spirv.workgroup_size[1] != 1 || spirv.workgroup_size[2] != 1 {
            bail!("{}: pipecast kernels are one-dimensional (workgroup size {:?})", spirv.name, spirv.workgroup_size);
        }
        let entry = std::ffi::CString::new(spirv.entry.as_str())?;
        // SAFETY: every create call below gets valid infos that outlive it.
        unsafe {
            let module = d.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&spirv.words), None)?;
            let layout_bindings: Vec<_> = spirv
                .bindings
                .iter()
                .map(|b| {
                    vk::DescriptorSetLayoutBinding::default()
                        .binding(b.binding)
                        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                        .descriptor_count(1)
                        .stage_flags(vk::ShaderStageFlags::COMPUTE)
                })
                .collect();
            let set_layout = d.create_descriptor_set_layout(
                &vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings),
                None,
            )?;
            let push_size = spirv.immediate_size;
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
                .name(&entry);
            let info = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(layout)];
            let pipeline = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(module, None);
            let pipeline = pipeline.map_err(|(_, e)| anyhow!("cannot create the {} pipeline: {e}", spirv.name))?[0];
            Ok(Kernel {
                device: d.clone(),
                name: spirv.name.clone(),
                pipeline,
                layout,
                set_layout,
                bindings: spirv.bindings.iter().map(|b| (b.name.clone(), b.binding)).collect(),
                push_size,
                workgroup_size: spirv.workgroup_size[0],
            })
        }
    }

    /// Records what `record` asks for into one command buffer, submits it
    /// and waits for it. Returns the GPU seconds of each named pass.
    pub fn record(&self, record: impl FnOnce(&mut Recording) -> Result<()>) -> Result<PassTimes> {
        // Nothing submits while a recording is open (a buffer made inside
        // one would): that is a bug in the caller, reported as such.
        let mut state = self
            .recorder
            .try_lock()
            .map_err(|_| anyhow!("internal error: a submission was asked for while another was being recorded"))?;
        let state = &mut *state;
        let d = &self.device;
        let cb = state.command_buffer;
        let start = std::time::Instant::now();
        // SAFETY: the command buffer is idle (the previous submission was waited for).
        unsafe {
            d.begin_command_buffer(
                cb,
                &vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )?;
        }
        let mut rec = Recording { gpu: self, state, cb, pass: "gpu", labels: Vec::new(), failed: None };
        rec.timestamp();
        let result = record(&mut rec);
        let Recording { state, labels, failed, .. } = rec;
        // SAFETY: recording into the command buffer begun above.
        unsafe {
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
            d.end_command_buffer(cb)?;
        }
        let outcome = result.and(failed.map_or(Ok(()), Err));
        if outcome.is_ok() {
            let cbs = [cb];
            let submit = [vk::SubmitInfo::default().command_buffers(&cbs)];
            self.submissions.fetch_add(1, Ordering::SeqCst);
            // SAFETY: the command buffer is complete; the fence is unsignalled.
            unsafe {
                d.queue_submit(self.queue, &submit, self.fence).map_err(|e| device_error(e, "vkQueueSubmit"))?;
                d.wait_for_fences(&[self.fence], true, u64::MAX).map_err(|e| device_error(e, "waiting for the GPU"))?;
                d.reset_fences(&[self.fence])?;
            }
        }
        // SAFETY: the GPU no longer uses the sets (the submission was waited for, or never made).
        unsafe {
            for &pool in &state.descriptor_pools {
                d.reset_descriptor_pool(pool, vk::DescriptorPoolResetFlags::empty())?;
            }
        }
        state.next_pool = 0;
        outcome?;
        let mut times = PassTimes::default();
        if self.timestamps {
            let mut ts = vec![0u64; labels.len() + 1];
            for (pool_index, chunk) in ts.chunks_mut(QUERIES_PER_POOL as usize).enumerate() {
                // SAFETY: these queries were written by the completed submission.
                unsafe {
                    d.get_query_pool_results(
                        state.query_pools[pool_index],
                        0,
                        chunk,
                        vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                    )?;
                }
            }
            for (i, label) in labels.iter().enumerate() {
                times.add(label, ts[i + 1].wrapping_sub(ts[i]) as f64 * self.timestamp_period * 1e-9);
            }
        } else {
            // No timestamps on this queue: the wall time of the whole submission.
            times.add("untimed", start.elapsed().as_secs_f64());
        }
        Ok(times)
    }

    /// Runs one kernel in a submission of its own (see `Recording::dispatch`).
    pub fn dispatch<P: bytemuck::Pod>(
        &self,
        kernel: &Kernel,
        buffers: &[(&str, &Buffer)],
        push: &P,
        invocations: u32,
    ) -> Result<f64> {
        Ok(self.record(|r| r.dispatch(kernel, buffers, push, invocations))?.total())
    }

    /// Queue submissions made so far (each waited for).
    pub fn submissions(&self) -> u64 {
        self.submissions.load(Ordering::SeqCst)
    }

    /// Kernel dispatches recorded into those submissions.
    pub fn dispatches(&self) -> u64 {
        self.dispatches.load(Ordering::SeqCst)
    }

    /// Records one command buffer with `record` and runs it (transfers).
    fn submit(&self, record: impl FnOnce(vk::CommandBuffer)) -> Result<f64> {
        self.record(|r| {
            record(r.cb);
            r.finish_command();
            Ok(())
        })
        .map(|t| t.total())
    }
}

/// Timestamp queries per query pool; a recording takes as many pools as its
/// commands need.
const QUERIES_PER_POOL: u32 = 512;
/// Descriptor sets per descriptor pool, and buffers per set at most.
const SETS_PER_POOL: u32 = 256;
const BUFFERS_PER_SET: u32 = 16;

/// What one recording reuses from the last: the command buffer, the
/// timestamp query pools and the descriptor pools its dispatches allocate
/// from (reset after each submission).
struct RecorderState {
    command_buffer: vk::CommandBuffer,
    query_pools: Vec<vk::QueryPool>,
    descriptor_pools: Vec<vk::DescriptorPool>,
    next_pool: usize,
}

/// GPU seconds per named pass, in the order the passes first ran.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PassTimes(pub Vec<(&'static str, f64)>);

impl PassTimes {
    pub fn add(&mut self, pass: &'static str, seconds: f64) {
        match self.0.iter_mut().find(|(p, _)| *p == pass) {
            Some((_, s)) => *s += seconds,
            None => self.0.push((pass, seconds)),
        }
    }

    pub fn merge(&mut self, other: &PassTimes) {
        for &(pass, s) in &other.0 {
            self.add(pass, s);
        }
    }

    pub fn total(&self) -> f64 {
        self.0.iter().map(|(_, s)| s).sum()
    }

    pub fn get(&self, pass: &str) -> f64 {
        self.0.iter().find(|(p, _)| *p == pass).map_or(0.0, |(_, s)| *s)
    }
}

/// One command buffer being recorded (`Gpu::record`). Every command is
/// followed by a barrier, so each sees what the ones before it wrote, and
/// by a timestamp, so its GPU time counts towards the current pass.
pub struct Recording<'a> {
    gpu: &'a Gpu,
    state: &'a mut RecorderState,
    cb: vk::CommandBuffer,
    pass: &'static str,
    /// The pass of each command recorded so far.
    labels: Vec<&'static str>,
    /// The first error met while recording (the submission is then skipped).
    failed: Option<anyhow::Error>,
}

impl Recording<'_> {
    /// Names the pass the following commands' GPU time counts towards.
    pub fn pass(&mut self, name: &'static str) {
        self.pass = name;
    }

    /// Runs `invocations` invocations of `kernel` with `buffers` bound by the
    /// names the kernel declares: every one of its bindings must be given,
    /// and nothing else. `push` is its immediate block.
    pub fn dispatch<P: bytemuck::Pod>(
        &mut self,
        kernel: &Kernel,
        buffers: &[(&str, &Buffer)],
        push: &P,
        invocations: u32,
    ) -> Result<()> {
        let push: &[u8] = bytemuck::bytes_of(push);
        let push = if std::mem::size_of::<P>() == 0 { &[] } else { push };
        if push.len() as u32 != kernel.push_size {
            bail!(
                "kernel {}: its immediate block is {} bytes, the dispatch gave {}",
                kernel.name,
                kernel.push_size,
                push.len()
            );
        }
        let bound = kernel.resolve(buffers)?;
        let groups = invocations.div_ceil(kernel.workgroup_size).max(1);
        let max = self.gpu.info.max_workgroup_count.max(1);
        let (gx, gy) = if groups <= max { (groups, 1) } else { (max, groups.div_ceil(max)) };
        if gy > max {
            bail!("{invocations} invocations exceed this device's workgroup limits");
        }
        let set = self.descriptor_set(kernel)?;
        let infos: Vec<[vk::DescriptorBufferInfo; 1]> = bound
            .iter()
            .map(|(_, b)| [vk::DescriptorBufferInfo::default().buffer(b.buffer).offset(0).range(b.size)])
            .collect();
        let writes: Vec<_> = bound
            .iter()
            .zip(&infos)
            .map(|((binding, _), info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(*binding)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .buffer_info(info)
            })
            .collect();
        let d = &self.gpu.device;
        // SAFETY: the set is fresh from a pool no submission in flight uses;
        // recording into the command buffer `Gpu::record` began.
        unsafe {
            d.update_descriptor_sets(&writes, &[]);
            d.cmd_bind_pipeline(self.cb, vk::PipelineBindPoint::COMPUTE, kernel.pipeline);
            d.cmd_bind_descriptor_sets(self.cb, vk::PipelineBindPoint::COMPUTE, kernel.layout, 0, &[set], &[]);
            if !push.is_empty() {
                d.cmd_push_constants(self.cb, kernel.layout, vk::ShaderStageFlags::COMPUTE, 0, push);
            }
            d.cmd_dispatch(self.cb, gx, gy, 1);
        }
        self.gpu.dispatches.fetch_add(1, Ordering::SeqCst);
        self.finish_command();
        Ok(())
    }

    /// Sets every byte of `b` to zero.
    pub fn zero(&mut self, b: &Buffer) {
        // SAFETY: the buffer is live and was created with TRANSFER_DST.
        unsafe { self.gpu.device.cmd_fill_buffer(self.cb, b.buffer, 0, vk::WHOLE_SIZE, 0) };
        self.finish_command();
    }

    /// Copies the first `bytes` bytes of `from` to the start of `to`.
    pub fn copy(&mut self, from: &Buffer, to: &Buffer, bytes: u64) {
        assert!(bytes <= from.size && bytes <= to.size, "buffer copy within both buffers");
        if bytes > 0 {
            let region = vk::BufferCopy::default().size(bytes);
            // SAFETY: both buffers are live, created with TRANSFER_SRC and
            // TRANSFER_DST, and the region lies within both.
            unsafe { self.gpu.device.cmd_copy_buffer(self.cb, from.buffer, to.buffer, &[region]) };
        }
        self.finish_command();
    }

    /// Writes `data` (at most 64 KiB, a multiple of 4 bytes) at the start
    /// of `b`, in order with the commands around it.
    pub fn write(&mut self, b: &Buffer, data: &[u8]) {
        assert!(
            data.len() <= 65536 && data.len().is_multiple_of(4) && data.len() as u64 <= b.size,
            "inline buffer write"
        );
        // SAFETY: as above; the size was checked against vkCmdUpdateBuffer's rules.
        unsafe { self.gpu.device.cmd_update_buffer(self.cb, b.buffer, 0, data) };
        self.finish_command();
    }

    /// A barrier after the last command, then its closing timestamp.
    fn finish_command(&mut self) {
        let d = &self.gpu.device;
        let barrier = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(
                vk::AccessFlags::SHADER_READ
                    | vk::AccessFlags::SHADER_WRITE
                    | vk::AccessFlags::TRANSFER_READ
                    | vk::AccessFlags::TRANSFER_WRITE,
            );
        let stages = vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER;
        // SAFETY: recording into an open command buffer.
        unsafe {
            d.cmd_pipeline_barrier(self.cb, stages, stages, vk::DependencyFlags::empty(), &[barrier], &[], &[]);
        }
        self.labels.push(self.pass);
        self.timestamp();
    }

    /// Writes the next timestamp query, taking a new query pool when the
    /// last is full.
    fn timestamp(&mut self) {
        if !self.gpu.timestamps || self.failed.is_some() {
            return;
        }
        let q = self.labels.len() as u32;
        let (pool_index, slot) = ((q / QUERIES_PER_POOL) as usize, q % QUERIES_PER_POOL);
        let d = &self.gpu.device;
        if pool_index == self.state.query_pools.len() {
            let qi =
                vk::QueryPoolCreateInfo::default().query_type(vk::QueryType::TIMESTAMP).query_count(QUERIES_PER_POOL);
            // SAFETY: valid device and create info.
            match unsafe { d.create_query_pool(&qi, None) } {
                Ok(pool) => self.state.query_pools.push(pool),
                Err(e) => {
                    self.failed = Some(anyhow!("cannot create a timestamp query pool: {e}"));
                    return;
                }
            }
        }
        let pool = self.state.query_pools[pool_index];
        // SAFETY: recording into an open command buffer; the pool is this device's.
        unsafe {
            if slot == 0 {
                d.cmd_reset_query_pool(self.cb, pool, 0, QUERIES_PER_POOL);
            }
            let stage =
                if q == 0 { vk::PipelineStageFlags::TOP_OF_PIPE } else { vk::PipelineStageFlags::BOTTOM_OF_PIPE };
            d.cmd_write_timestamp(self.cb, stage, pool, slot);
        }
    }

    /// A descriptor set for `kernel` from this recording's pools.
    fn descriptor_set(&mut self, kernel: &Kernel) -> Result<vk::DescriptorSet> {
        let d = &self.gpu.device;
        let layouts = [kernel.set_layout];
        loop {
            if self.state.next_pool == self.state.descriptor_pools.len() {
                let sizes = [vk::DescriptorPoolSize::default()
                    .ty(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(SETS_PER_POOL * BUFFERS_PER_SET)];
                let info = vk::DescriptorPoolCreateInfo::default().max_sets(SETS_PER_POOL).pool_sizes(&sizes);
                // SAFETY: valid device and create info.
                let pool = unsafe { d.create_descriptor_pool(&info, None) }?;
                self.state.descriptor_pools.push(pool);
            }
            let pool = self.state.descriptor_pools[self.state.next_pool];
            let info = vk::DescriptorSetAllocateInfo::default().descriptor_pool(pool).set_layouts(&layouts);
            // SAFETY: the pool and layout belong to this device.
            match unsafe { d.allocate_descriptor_sets(&info) } {
                Ok(sets) => return Ok(sets[0]),
                Err(vk::Result::ERROR_OUT_OF_POOL_MEMORY | vk::Result::ERROR_FRAGMENTED_POOL) => {
                    self.state.next_pool += 1;
                }
                Err(e) => bail!("cannot allocate a descriptor set for {}: {e}", kernel.name),
            }
        }
    }
}

impl Kernel {
    /// The kernel's bindings paired with the buffers named for them, or an
    /// error naming the first binding without a buffer or name without a binding.
    fn resolve<'b>(&self, buffers: &[(&str, &'b Buffer)]) -> Result<Vec<(u32, &'b Buffer)>> {
        for (i, (name, _)) in buffers.iter().enumerate() {
            if !self.bindings.iter().any(|(n, _)| n == name) {
                let names: Vec<&str> = self.bindings.iter().map(|(n, _)| n.as_str()).collect();
                bail!("kernel {} has no binding `{name}` (its bindings: {})", self.name, names.join(", "));
            }
            if buffers[..i].iter().any(|(n, _)| n == name) {
                bail!("kernel {}: `{name}` is bound twice", self.name);
            }
        }
        self.bindings
            .iter()
            .map(|(name, binding)| match buffers.iter().find(|(n, _)| n == name) {
                Some((_, b)) => Ok((*binding, *b)),
                None => Err(anyhow!("kernel {}: no buffer is bound to `{name}`", self.name)),
            })
            .collect()
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// True when the kernel declares (and uses) a storage buffer `name`.
    pub fn has_binding(&self, name: &str) -> bool {
        self.bindings.iter().any(|(n, _)| n == name)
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
            self.device.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: destroying in reverse order of creation after the device is idle.
        unsafe {
            let _ = self.device.device_wait_idle();
            if let Ok(state) = self.recorder.get_mut() {
                for &q in &state.query_pools {
                    self.device.destroy_query_pool(q, None);
                }
                for &p in &state.descriptor_pools {
                    self.device.destroy_descriptor_pool(p, None);
                }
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
