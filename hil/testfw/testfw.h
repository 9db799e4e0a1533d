/* Wiring and wire format of the harness's own test firmware (not Ragno's). */
#ifndef TESTFW_H
#define TESTFW_H

/*
 * Host -> master (UART0, 115200 8N1):
 *   'P'               -> 'p'
 *   'R' u16[18] (LE)  -> refs to the six legs, then 'r'
 *   'C' u8 mask       -> clear the block of the legs in mask, then 'c'
 *   'M'               -> 'm' then per leg: status, pot0..2 (u16 LE), then
 *                        the master's ADC0..2 (u16 LE): 1 + 42 + 6 bytes
 * Master -> leg (SPI, CS on PA0..PA5, active low): TF_XFER bytes,
 *   byte 0 command ('W' refs follow, 'C' clear block, 'Q' query), then
 *   w0, w1, w2 (u16 LE); the leg answers in the same window with
 *   status, pot0..2 (u16 LE), 0.
 * Leg: servo 0 on OC1A (PB1, Timer1 mode 14), servos 1, 2 in software on
 *   PD5, PD6; pots on ADC0..2; foot switch on PD2/INT0 (low = closed).
 */
#define TF_XFER 8
#define TF_ST_FOOT 0x01
#define TF_ST_BLOCKED 0x02
#define TF_ST_REFS 0x04

#endif
