//! mochi-blimp-fw — the blimp firmware (ESP32-C3; ESP32-S3 with feature `esp32s3`).
//!
//! Thin by design: every flight decision (estimation, control, mixing, autonomy, arming and
//! ESC calibration, lease and failsafes, the parameter store, radio authentication) lives
//! in the host-tested `mochi-blimp` brain, and every driver and adapter in the host-tested
//! `mochi-drivers`. This binary wires peripherals to them. Pins follow the XIAO layout
//! (D-pins; the GPIOs below are the C3's, see `xiao!`):
//!
//! - I²C0 (GPIO6 SDA / GPIO7 SCL, 400 kHz), shared: BNO085 IMU (0x4A), BMP390 barometer
//!   (0x77), GY-US42V2 range finder (0x70), sampled by `mochi_drivers::hub::SensorHub`;
//! - LEDC, one 50 Hz 14-bit timer: servos on GPIO2 / GPIO3, ESCs on GPIO9 / GPIO10;
//! - UART1 (GPIO21 TX / GPIO20 RX, 115200 8N1) to the camera: iBus in, mode bytes out;
//! - ADC1 on GPIO4: battery (through a 2:1 divider);
//! - the chip flash (esp-storage): the brain's store (parameters, epochs, identity; four
//!   4 KiB sectors) at 0x9000, inside the default partition table's `nvs` partition, which
//!   nothing else uses in this firmware;
//! - ESP-NOW: receptions into the brain, its frames out;
//! - USB-Serial-JTAG: identity and `Provision` (the only way a swarm key gets in);
//! - a 200 Hz control loop (in `main`, paced by `mochi_drivers::pacer::Pacer`, which counts
//!   overruns; the brain reports its own step-gap overruns in telemetry), and a watchdog
//!   (TIMG1, 500 ms, system reset) fed by that loop.
//!
//! Depends on esp-hal, esp-radio, esp-rtos (embassy), esp-storage, mochi-blimp,
//! mochi-drivers and mochi-proto.
#![no_std]
#![no_main]

use core::cell::RefCell;

use embassy_executor::Spawner;
use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex as Cs;
use embassy_sync::channel::Channel;
use embassy_time::{Instant, Timer};
use embedded_hal_bus::i2c::RefCellDevice;
use esp_backtrace as _;
use esp_hal::analog::adc::{Adc, AdcConfig, Attenuation};
use esp_hal::clock::CpuClock;
use esp_hal::gpio::DriveMode;
use esp_hal::i2c::master::{Config as I2cConfig, I2c};
use esp_hal::ledc::channel::{self, ChannelHW, ChannelIFace};
use esp_hal::ledc::timer::{self, TimerIFace};
use esp_hal::ledc::{LSGlobalClkSource, Ledc, LowSpeed};
use esp_hal::time::Rate;
use esp_hal::timer::timg::{MwdtStage, MwdtStageAction, TimerGroup};
use esp_hal::uart::{Config as UartConfig, Uart};
use esp_hal::usb::usb_serial_jtag::{UsbSerialJtag, UsbSerialJtagRx, UsbSerialJtagTx};
use esp_radio::esp_now::{
    EspNowManager, EspNowReceiver, EspNowSender, EspNowWifiInterface, PeerInfo,
};
use esp_storage::FlashStorage;
use mochi_blimp::{Blimp, BlimpConfig, RadioRx, RadioTx, StepOutput};
use mochi_drivers::battery::BatteryScale;
use mochi_drivers::bmp390::{self, Bmp390};
use mochi_drivers::bno08x::{self, Bno08x};
use mochi_drivers::camera::CameraPort;
use mochi_drivers::flash::NorRegion;
use mochi_drivers::hub::{HubConfig, SensorHub};
use mochi_drivers::pacer::Pacer;
use mochi_drivers::pwm::OutputMap;
use mochi_drivers::us42::{self, Us42};
use mochi_drivers::usb_link::UsbSession;
use mochi_proto::frame::MAX_FRAME;
use mochi_proto::ids::Mac;

/// XIAO ESP32-C3 pins (D-pin → GPIO). The battery is on D2: the C3's D8 has no ADC.
#[cfg(feature = "esp32c3")]
macro_rules! xiao {
    ($p:ident, D0) => {
        $p.GPIO2
    };
    ($p:ident, D1) => {
        $p.GPIO3
    };
    ($p:ident, D4) => {
        $p.GPIO6
    };
    ($p:ident, D5) => {
        $p.GPIO7
    };
    ($p:ident, D6) => {
        $p.GPIO21
    };
    ($p:ident, D7) => {
        $p.GPIO20
    };
    ($p:ident, D9) => {
        $p.GPIO9
    };
    ($p:ident, D10) => {
        $p.GPIO10
    };
    ($p:ident, BATTERY) => {
        $p.GPIO4
    };
}

/// XIAO ESP32-S3 pins (D-pin → GPIO), the original MochiSwarm wiring. Not built in CI (the
/// Xtensa toolchain comes from espup).
#[cfg(feature = "esp32s3")]
macro_rules! xiao {
    ($p:ident, D0) => {
        $p.GPIO1
    };
    ($p:ident, D1) => {
        $p.GPIO2
    };
    ($p:ident, D4) => {
        $p.GPIO5
    };
    ($p:ident, D5) => {
        $p.GPIO6
    };
    ($p:ident, D6) => {
        $p.GPIO43
    };
    ($p:ident, D7) => {
        $p.GPIO44
    };
    ($p:ident, D9) => {
        $p.GPIO8
    };
    ($p:ident, D10) => {
        $p.GPIO9
    };
    ($p:ident, BATTERY) => {
        $p.GPIO7
    };
}

esp_bootloader_esp_idf::esp_app_desc!();

/// Heap for esp-radio (ESP32-C3 figure from the toolchain notes).
const HEAP_BYTES: usize = 66_320;
/// Control period: 200 Hz.
const CONTROL_PERIOD_US: u64 = 5_000;
/// Range finder cycle.
const RANGE_MS: u32 = 100;
/// The brain's store on the chip flash ([`mochi_blimp::store::STORE_SIZE`] bytes).
const STORE_AT: u32 = 0x9000;
/// End of the default partition table's `nvs` partition.
const NVS_END: u32 = 0xF000;
const _: () = assert!(STORE_AT as usize + mochi_blimp::store::STORE_SIZE <= NVS_END as usize);
/// ESP-NOW channel (build-time `MOCHI_CHANNEL`, default 1); must match the dongle's.
const CHANNEL: u8 = parse_u8(option_env!("MOCHI_CHANNEL"), 1);
/// Battery: 12-bit ADC at 11 dB (≈ 2.5 V full scale) behind a 2:1 divider.
const BATTERY: BatteryScale = BatteryScale {
    full_scale_count: 4095,
    full_scale_v: 2.5,
    divider: 2.0,
};

type Chunk = heapless::Vec<u8, 64>;
type Frame = heapless::Vec<u8, MAX_FRAME>;

static RADIO_IN: Channel<Cs, RadioRx, 8> = Channel::new();
static RADIO_OUT: Channel<Cs, RadioTx, 16> = Channel::new();
static USB_IN: Channel<Cs, Chunk, 4> = Channel::new();
static USB_OUT: Channel<Cs, Frame, 2> = Channel::new();

fn must<T, E>(r: Result<T, E>, what: &'static str) -> T {
    match r {
        Ok(v) => v,
        Err(_) => panic!("{}", what),
    }
}

#[embassy_executor::task]
async fn radio_rx(mut rx: EspNowReceiver) {
    loop {
        let r = rx.receive_async().await;
        let Ok(data) = heapless::Vec::from_slice(r.data()) else {
            continue; // longer than any mochi radio frame
        };
        let rssi = r.info.rx_control.rssi.clamp(i32::from(i8::MIN), 0) as i8;
        // Full queue: the control loop is behind; the brain's replay window and the
        // station's retries cover the loss.
        let _ = RADIO_IN.try_send(RadioRx {
            src_mac: Mac(r.info.src_address),
            data,
            rssi,
        });
    }
}

#[embassy_executor::task]
async fn radio_tx(manager: EspNowManager, mut sender: EspNowSender) {
    loop {
        let tx = RADIO_OUT.receive().await;
        if tx.dst != Mac::BROADCAST && !manager.peer_exists(&tx.dst.0) {
            let _ = manager.add_peer(PeerInfo {
                interface: EspNowWifiInterface::Station,
                peer_address: tx.dst.0,
                lmk: None,
                channel: None,
                encrypt: false,
            });
        }
        let _ = sender.send_async(&tx.dst.0, &tx.data).await;
    }
}

#[embassy_executor::task]
async fn usb_rx(mut rx: UsbSerialJtagRx<'static, esp_hal::Async>) {
    let mut buf = [0u8; 64];
    loop {
        if let Ok(n) = embedded_io_async::Read::read(&mut rx, &mut buf).await
            && let Ok(chunk) = Chunk::from_slice(&buf[..n.min(buf.len())])
            && !chunk.is_empty()
        {
            USB_IN.send(chunk).await;
        }
    }
}

#[embassy_executor::task]
async fn usb_tx(mut tx: UsbSerialJtagTx<'static, esp_hal::Async>) {
    loop {
        let f = USB_OUT.receive().await;
        let _ = embedded_io_async::Write::write_all(&mut tx, &f).await;
        let _ = embedded_io_async::Write::flush(&mut tx).await;
    }
}

#[esp_rtos::main]
async fn main(spawner: Spawner) -> ! {
    let p = esp_hal::init(esp_hal::Config::default().with_cpu_clock(CpuClock::max()));
    esp_alloc::heap_allocator!(size: HEAP_BYTES);
    let timg0 = TimerGroup::new(p.TIMG0);
    esp_rtos::start(timg0.timer0, p.FROM_CPU_INTR0);

    // Outputs first, in their safe state, before anything slow happens.
    let map = OutputMap::default();
    let mut ledc = Ledc::new(p.LEDC);
    ledc.set_global_slow_clock(LSGlobalClkSource::APBClk);
    let mut pwm_timer = ledc.timer::<LowSpeed>(timer::Number::Timer0);
    must(
        pwm_timer.configure(timer::config::Config {
            duty: timer::config::Duty::Duty14Bit,
            clock_source: timer::LSClockSource::APBClk,
            frequency: Rate::from_hz(50),
        }),
        "LEDC timer",
    );
    let mut servo0 = ledc.channel(channel::Number::Channel0, xiao!(p, D0));
    let mut servo1 = ledc.channel(channel::Number::Channel1, xiao!(p, D1));
    let mut esc0 = ledc.channel(channel::Number::Channel2, xiao!(p, D9));
    let mut esc1 = ledc.channel(channel::Number::Channel3, xiao!(p, D10));
    for ch in [&mut servo0, &mut servo1, &mut esc0, &mut esc1] {
        must(
            ch.configure(channel::config::Config {
                timer: &pwm_timer,
                duty_pct: 0,
                drive_mode: DriveMode::PushPull,
            }),
            "LEDC channel",
        );
    }
    let write = |d: mochi_drivers::pwm::OutputDuties| {
        servo0.set_duty_hw(d.servos[0]);
        servo1.set_duty_hw(d.servos[1]);
        esc0.set_duty_hw(d.escs[0]);
        esc1.set_duty_hw(d.escs[1]);
    };
    write(map.safe());

    let mut wdt = TimerGroup::new(p.TIMG1).wdt;
    wdt.set_timeout(MwdtStage::Stage0, esp_hal::time::Duration::from_millis(500));
    wdt.set_stage_action(MwdtStage::Stage0, MwdtStageAction::ResetSystem);
    wdt.enable();

    let mac = Mac(esp_hal::efuse::base_mac_address()
        .as_bytes()
        .try_into()
        .unwrap_or([0; 6]));

    // The brain boots its store: parameters, epochs and the provisioned identity (with no
    // key in the configuration, the stored identity supplies key, swarm id and radio id).
    let store = must(
        NorRegion::new(
            FlashStorage::new(p.FLASH),
            STORE_AT,
            mochi_blimp::store::STORE_SIZE as u32,
        ),
        "store region",
    );
    let mut cfg = BlimpConfig::new(mac, 0, 0);
    cfg.seed = u64::from(esp_hal::rng::Rng::new().random()) << 32
        | u64::from(esp_hal::rng::Rng::new().random());
    wdt.feed();
    let mut brain = Blimp::new(cfg, store);
    wdt.feed();
    let mut usb = UsbSession::new(mac, fw_version());

    // Radio.
    let wifi = must(
        esp_radio::wifi::WifiController::new(p.WIFI, Default::default()),
        "Wi-Fi init",
    );
    let esp_now = wifi.esp_now();
    let _ = esp_now.set_channel(CHANNEL);
    let (manager, sender, receiver) = esp_now.split();
    let (urx, utx) = UsbSerialJtag::new(p.USB_DEVICE).into_async().split();
    match (
        radio_rx(receiver),
        radio_tx(manager, sender),
        usb_rx(urx),
        usb_tx(utx),
    ) {
        (Ok(a), Ok(b), Ok(c), Ok(d)) => {
            spawner.spawn(a);
            spawner.spawn(b);
            spawner.spawn(c);
            spawner.spawn(d);
        }
        _ => panic!("task spawn failed"),
    }

    // Sensors on one shared I²C bus.
    let i2c = must(
        I2c::new(
            p.I2C0,
            I2cConfig::default().with_frequency(Rate::from_khz(400)),
        ),
        "I2C config",
    )
    .with_sda(xiao!(p, D4))
    .with_scl(xiao!(p, D5));
    let bus = RefCell::new(i2c);
    let mut imu = Bno08x::new(RefCellDevice::new(&bus), bno08x::ADDRESS);
    let _ = imu.soft_reset();
    for (report, us) in [
        // Rotation vector: heading from magnetic north, the paper's world frame.
        (bno08x::REPORT_ROTATION, 5_000),
        (bno08x::REPORT_GYRO, 5_000),
        (bno08x::REPORT_ACCEL, 10_000),
    ] {
        let _ = imu.enable(report, us);
    }
    let baro = Bmp390::new(RefCellDevice::new(&bus), bmp390::ADDRESS_HIGH).ok();
    let range = Us42::new(RefCellDevice::new(&bus), us42::ADDRESS, RANGE_MS);
    let hub_cfg = HubConfig {
        battery: BATTERY,
        ..HubConfig::default()
    };
    let mut sensors = SensorHub::new(imu, baro, range, || RefCellDevice::new(&bus), hub_cfg);

    let uart = must(
        Uart::new(p.UART1, UartConfig::default().with_baudrate(115_200)),
        "UART1 config",
    )
    .with_tx(xiao!(p, D6))
    .with_rx(xiao!(p, D7));
    let mut camera = CameraPort::new(uart);

    let mut adc_cfg = AdcConfig::new();
    let mut batt_pin = adc_cfg.enable_pin(xiao!(p, BATTERY), Attenuation::_11dB);
    let mut adc = Adc::new(p.ADC1, adc_cfg);

    let mut pacer = Pacer::new(CONTROL_PERIOD_US);
    let mut radio: heapless::Vec<RadioRx, 8> = heapless::Vec::new();
    let mut frame = [0u8; MAX_FRAME];
    let mut cam_buf = [0u8; 128];
    // The brain's output, reused every step (about 4 KiB: not copied per step).
    let mut out = StepOutput::default();
    loop {
        let t0 = Instant::now().as_micros();
        let now = t0 / 1000;
        wdt.feed();

        // USB: identity and provisioning (never over the radio).
        while let Ok(chunk) = USB_IN.try_receive() {
            usb.on_bytes(&chunk, &mut brain);
        }
        while USB_OUT.free_capacity() > 0 {
            let Some(n) = usb.poll_tx(&mut frame) else {
                break;
            };
            if let Ok(f) = Frame::from_slice(&frame[..n]) {
                let _ = USB_OUT.try_send(f);
            }
        }

        // Sensors: only new samples go in (the hub decides what is read when).
        let s = sensors.sample(now, || {
            for _ in 0..1000 {
                match adc.read_oneshot(&mut batt_pin) {
                    Ok(v) => return Some(v),
                    Err(nb::Error::WouldBlock) => {}
                    Err(nb::Error::Other(())) => return None,
                }
            }
            None
        });

        // Camera and radio in, one brain step, everything out.
        let cam_in = camera.poll_rx(&mut cam_buf);
        radio.clear();
        while let Ok(r) = RADIO_IN.try_receive() {
            if radio.push(r).is_err() {
                break;
            }
        }
        brain.step_into(now, &s, cam_in, &radio, &mut out);
        write(map.duties(out.actuators.servos_deg, out.actuators.motors_us));
        camera.send(&out.camera_out);
        for tx in &out.radio_out {
            let _ = RADIO_OUT.try_send(tx.clone());
        }

        let next = pacer.finish(t0, Instant::now().as_micros());
        Timer::at(Instant::from_micros(next)).await;
    }
}

/// Parses a decimal u8 at compile time (`default` if absent or invalid).
const fn parse_u8(s: Option<&str>, default: u8) -> u8 {
    let Some(s) = s else { return default };
    let b = s.as_bytes();
    if b.is_empty() {
        return default;
    }
    let mut i = 0;
    let mut v: u32 = 0;
    while i < b.len() {
        if b[i] < b'0' || b[i] > b'9' || v > 255 {
            return default;
        }
        v = v * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    if v > 255 { default } else { v as u8 }
}

/// This crate's version as the `Hello` triple.
const fn fw_version() -> (u8, u8, u8) {
    (
        parse_u8(option_env!("CARGO_PKG_VERSION_MAJOR"), 0),
        parse_u8(option_env!("CARGO_PKG_VERSION_MINOR"), 0),
        parse_u8(option_env!("CARGO_PKG_VERSION_PATCH"), 0),
    )
}
