/* The master's UART on our own pseudo-terminal (no uart_pty, no /tmp). */
#ifndef PTYUART_H
#define PTYUART_H

#include <limits.h>
#include <stdint.h>

#include <avr_uart.h>

#include "hil.h"

#define PTY_BUF 65536

typedef struct {
	int mfd, sfd;			/* master side, a held slave side */
	char slave[64];			/* /dev/pts/N */
	char link[PATH_MAX];		/* symlink to it, "" = none */
	hil_core_t *core;
	avr_uart_t *uart;
	avr_irq_t *rx_irq;
	uint8_t in[PTY_BUF];		/* pty -> AVR, not yet on the wire */
	uint32_t in_head, in_len;
	uint8_t out[PTY_BUF];		/* AVR -> pty, not yet written */
	uint32_t out_len;
	int feeding;			/* the byte-clock timer is armed */
	int64_t rx_done_ns;		/* last byte fully received */
	uint64_t rx_bytes, tx_bytes, rx_held;
} hil_pty_t;

/* Creates the pty (raw, non-blocking) and the symlink; 0 on success. */
int pty_open(hil_pty_t *p, const char *link);
/* Connects it to UART `uart` ('0'/'1') of the core; 0 on success. */
int pty_attach(hil_pty_t *p, hil_core_t *core, char uart);
/* Moves bytes both ways; call often (every ~1 ms simulated). */
void pty_pump(hil_pty_t *p);
/* Pulls the cable: the pty closes, the symlink goes, bytes in flight lost. */
void pty_unplug(hil_pty_t *p);
/* Puts it back: a fresh pty at the same symlink; 0 on success. */
int pty_plug(hil_pty_t *p);
/* Removes the symlink (the process exits right after). */
void pty_unlink(hil_pty_t *p);

#endif
