//! mochi-dongle-fw — the ESP-NOW ↔ USB bridge firmware (ESP32-C3; ESP32-S3 with feature
//! `esp32s3`).
//!
//! Thin by design: every decision the bridge makes (framing, peer cache, priority queues,
//! send status, stats, `Hello`, reboot) lives in the host-tested `mochi-dongle` core. This
//! binary only wires peripherals to it:
//!
//! - `host_rx` / `host_tx`: the host link (USB-Serial-JTAG; UART0 with feature `uart-host`),
//!   raw bytes in, encoded frames out. No text is ever written to this link: panics print
//!   on UART0 through esp-println (with `uart-host` that is the host link: the station skips
//!   them as garbage).
//! - `radio_rx` / `radio_tx`: ESP-NOW receptions in; peer-table changes, channel changes and
//!   transmissions out, each transmission's outcome reported back to the core.
//! - the bridge loop (in `main`): owns the core, feeds it events and pumps its outputs; it
//!   feeds the watchdog (1 s timeout, system reset) on every pass and wakes every 10 ms.
//!
//! Depends on esp-hal, esp-radio, esp-rtos (embassy), mochi-dongle and mochi-proto.
#![no_std]
#![no_main]

use embassy_executor::Spawner;
use embassy_futures::select::{Either4, select4};
use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex as Cs;
use embassy_sync::channel::{Channel, TrySendError};
use embassy_time::{Duration, Instant, Ticker};
use esp_backtrace as _;
use esp_hal::clock::CpuClock;
use esp_hal::timer::timg::{MwdtStage, MwdtStageAction, TimerGroup};
use esp_radio::esp_now::{
    EspNowError, EspNowManager, EspNowReceiver, EspNowSender, EspNowWifiInterface, PeerInfo,
};
use mochi_dongle::{Dongle, DongleConfig, RadioOp, RadioResult};
use mochi_proto::frame::MAX_FRAME;
use mochi_proto::ids::Mac;
use mochi_proto::serial::Payload;

esp_bootloader_esp_idf::esp_app_desc!();

/// Heap for esp-radio (ESP32-C3 figure from the toolchain notes).
const HEAP_BYTES: usize = 66_320;
/// Bytes per host read.
const HOST_CHUNK: usize = 64;

type Chunk = heapless::Vec<u8, HOST_CHUNK>;
type Frame = heapless::Vec<u8, MAX_FRAME>;

/// One ESP-NOW reception.
struct Rx {
    src: Mac,
    rssi: i8,
    data: Payload,
}

static HOST_IN: Channel<Cs, Chunk, 8> = Channel::new();
static HOST_OUT: Channel<Cs, Frame, 4> = Channel::new();
static RADIO_IN: Channel<Cs, Rx, 8> = Channel::new();
static RADIO_OPS: Channel<Cs, RadioOp, 2> = Channel::new();
static RADIO_DONE: Channel<Cs, RadioResult, 2> = Channel::new();

#[cfg(not(feature = "uart-host"))]
mod host {
    pub type Rx = esp_hal::usb::usb_serial_jtag::UsbSerialJtagRx<'static, esp_hal::Async>;
    pub type Tx = esp_hal::usb::usb_serial_jtag::UsbSerialJtagTx<'static, esp_hal::Async>;
}
#[cfg(feature = "uart-host")]
mod host {
    pub type Rx = esp_hal::uart::UartRx<'static, esp_hal::Async>;
    pub type Tx = esp_hal::uart::UartTx<'static, esp_hal::Async>;
}

fn now_ms() -> u64 {
    Instant::now().as_millis()
}

#[embassy_executor::task]
async fn host_rx(mut rx: host::Rx) {
    let mut buf = [0u8; HOST_CHUNK];
    loop {
        if let Ok(n) = embedded_io_async::Read::read(&mut rx, &mut buf).await
            && let Ok(chunk) = Chunk::from_slice(&buf[..n.min(HOST_CHUNK)])
            && !chunk.is_empty()
        {
            HOST_IN.send(chunk).await;
        }
    }
}

#[embassy_executor::task]
async fn host_tx(mut tx: host::Tx) {
    loop {
        let frame = HOST_OUT.receive().await;
        // A write error (host gone) drops the frame; the core counts nothing here because
        // the station detects the gap from sequence numbers and stats.
        let _ = embedded_io_async::Write::write_all(&mut tx, &frame).await;
        let _ = embedded_io_async::Write::flush(&mut tx).await;
    }
}

#[embassy_executor::task]
async fn radio_rx(mut rx: EspNowReceiver) {
    loop {
        let r = rx.receive_async().await;
        let Ok(data) = Payload::from_slice(r.data()) else {
            continue; // longer than any mochi radio frame: not ours
        };
        let rssi = r.info.rx_control.rssi.clamp(i32::from(i8::MIN), 0) as i8;
        RADIO_IN
            .send(Rx {
                src: Mac(r.info.src_address),
                rssi,
                data,
            })
            .await;
    }
}

fn peer(mac: Mac) -> PeerInfo {
    PeerInfo {
        interface: EspNowWifiInterface::Station,
        peer_address: mac.0,
        lmk: None,
        channel: None,
        encrypt: false,
    }
}

#[embassy_executor::task]
async fn radio_tx(manager: EspNowManager, mut sender: EspNowSender) {
    // Unicast peers this task added to the driver (the broadcast peer is esp-radio's own).
    let mut added: heapless::Vec<Mac, { mochi_dongle::PEER_SLOTS + 1 }> = heapless::Vec::new();
    loop {
        match RADIO_OPS.receive().await {
            RadioOp::SetChannel(ch) => {
                let _ = manager.set_channel(ch);
            }
            RadioOp::ClearPeers => {
                for mac in added.iter() {
                    let _ = manager.remove_peer(&mac.0);
                }
                added.clear();
            }
            RadioOp::RemovePeer(mac) => {
                let _ = manager.remove_peer(&mac.0);
                added.retain(|m| *m != mac);
            }
            RadioOp::Transmit(t) => {
                if let Some(mac) = t.remove_peer {
                    let _ = manager.remove_peer(&mac.0);
                    added.retain(|m| *m != mac);
                }
                if let Some(mac) = t.add_peer
                    && !manager.peer_exists(&mac.0)
                    && manager.add_peer(peer(mac)).is_ok()
                {
                    let _ = added.push(mac);
                }
                let result = match sender.send_async(&t.dst.0, &t.payload).await {
                    Ok(()) => RadioResult::Ok,
                    Err(EspNowError::SendFailed) => RadioResult::NoAck,
                    Err(_) => RadioResult::Error,
                };
                RADIO_DONE.send(result).await;
            }
        }
    }
}

fn spawn_failed() -> ! {
    panic!("task spawn failed (pool exhausted)")
}

#[esp_rtos::main]
async fn main(spawner: Spawner) -> ! {
    let peripherals = esp_hal::init(esp_hal::Config::default().with_cpu_clock(CpuClock::max()));
    esp_alloc::heap_allocator!(size: HEAP_BYTES);
    let timg0 = TimerGroup::new(peripherals.TIMG0);
    esp_rtos::start(timg0.timer0, peripherals.FROM_CPU_INTR0);

    let mut wdt = TimerGroup::new(peripherals.TIMG1).wdt;
    wdt.set_timeout(
        MwdtStage::Stage0,
        esp_hal::time::Duration::from_millis(1000),
    );
    wdt.set_stage_action(MwdtStage::Stage0, MwdtStageAction::ResetSystem);
    wdt.enable();

    let mac = Mac(esp_hal::efuse::base_mac_address()
        .as_bytes()
        .try_into()
        .unwrap_or([0; 6]));

    let Ok(wifi) = esp_radio::wifi::WifiController::new(peripherals.WIFI, Default::default())
    else {
        panic!("Wi-Fi init failed")
    };
    let (manager, sender, receiver) = wifi.esp_now().split();

    #[cfg(not(feature = "uart-host"))]
    let (hrx, htx) = esp_hal::usb::usb_serial_jtag::UsbSerialJtag::new(peripherals.USB_DEVICE)
        .into_async()
        .split();
    #[cfg(feature = "uart-host")]
    let (hrx, htx) = {
        let cfg = esp_hal::uart::Config::default().with_baudrate(921_600);
        let Ok(uart) = esp_hal::uart::Uart::new(peripherals.UART0, cfg) else {
            panic!("UART0 config rejected")
        };
        // UART0's default pins: GPIO21/GPIO20 on the C3, GPIO43/GPIO44 on the S3.
        #[cfg(feature = "esp32c3")]
        let uart = uart.with_tx(peripherals.GPIO21).with_rx(peripherals.GPIO20);
        #[cfg(feature = "esp32s3")]
        let uart = uart.with_tx(peripherals.GPIO43).with_rx(peripherals.GPIO44);
        uart.into_async().split()
    };

    match (
        host_rx(hrx),
        host_tx(htx),
        radio_rx(receiver),
        radio_tx(manager, sender),
    ) {
        (Ok(a), Ok(b), Ok(c), Ok(d)) => {
            spawner.spawn(a);
            spawner.spawn(b);
            spawner.spawn(c);
            spawner.spawn(d);
        }
        _ => spawn_failed(),
    }

    let mut cfg = DongleConfig::new(mac);
    cfg.fw_version = fw_version();
    let mut dongle = Dongle::new(cfg, now_ms());
    let mut pending: Option<RadioOp> = None;
    let mut ticker = Ticker::every(Duration::from_millis(10));
    let mut frame = [0u8; MAX_FRAME];
    loop {
        wdt.feed();
        // Radio: hand over what the core wants done, one op at a time, without losing one.
        loop {
            let op = match pending.take() {
                Some(op) => op,
                None => match dongle.poll_radio(now_ms()) {
                    Some(op) => op,
                    None => break,
                },
            };
            if let Err(TrySendError::Full(op)) = RADIO_OPS.try_send(op) {
                pending = Some(op);
                break;
            }
        }
        // Host: only take frames from the core when they can be queued.
        while HOST_OUT.free_capacity() > 0 {
            let Some(n) = dongle.poll_serial(&mut frame) else {
                break;
            };
            if let Ok(f) = Frame::from_slice(&frame[..n]) {
                let _ = HOST_OUT.try_send(f);
            }
        }
        match select4(
            HOST_IN.receive(),
            RADIO_IN.receive(),
            RADIO_DONE.receive(),
            ticker.next(),
        )
        .await
        {
            Either4::First(chunk) => dongle.on_serial(&chunk, now_ms()),
            Either4::Second(rx) => dongle.on_radio_rx(rx.src, rx.rssi, &rx.data),
            Either4::Third(result) => dongle.on_radio_done(result),
            Either4::Fourth(()) => {} // periodic wake: watchdog and core housekeeping
        }
    }
}

/// This crate's version as the `Hello` triple.
const fn fw_version() -> (u8, u8, u8) {
    const fn num(s: &str) -> u8 {
        let b = s.as_bytes();
        let mut i = 0;
        let mut v: u32 = 0;
        while i < b.len() {
            v = v * 10 + (b[i] - b'0') as u32;
            i += 1;
        }
        if v > 255 { 255 } else { v as u8 }
    }
    (
        num(env!("CARGO_PKG_VERSION_MAJOR")),
        num(env!("CARGO_PKG_VERSION_MINOR")),
        num(env!("CARGO_PKG_VERSION_PATCH")),
    )
}
