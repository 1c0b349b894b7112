//! Real-time priority for the output thread, so that on a loaded box the output cycle keeps its
//! period. Only that thread: a real-time pipeline starved the capture threads in the emulated
//! guest (measured), and the supervisor's deadlines catch a pipeline that falls behind. Needs CAP_SYS_NICE or an RTPRIO
//! rlimit (`LimitRTPRIO=` in the unit); without either it logs a warning and runs at normal
//! priority.

/// Puts the calling thread under SCHED_FIFO at `priority` (1-99).
pub fn raise(thread: &str, priority: i32) {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: pthread_self() is the calling thread; `param` is a valid sched_param for the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc != 0 {
        tracing::warn!(
            "{thread} thread: SCHED_FIFO {priority} refused ({}); running at normal priority",
            std::io::Error::from_raw_os_error(rc)
        );
    }
}

/// Lowers the calling thread to nice 19: background work (the incident writer) that yields to
/// every normal thread but, unlike SCHED_IDLE, is not starved when the box is saturated (a
/// starved writer would skip every later incident). Lowering one's own priority needs no
/// privilege; a refusal is logged and the thread runs at normal priority.
pub fn lower_to_background(thread: &str) {
    // SAFETY: gettid has no preconditions; setpriority on a thread id changes only that thread on
    // Linux, and its arguments are plain integers.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 19) };
    if rc != 0 {
        tracing::warn!(
            "{thread} thread: nice 19 refused ({}); running at normal priority",
            std::io::Error::last_os_error()
        );
    }
}
