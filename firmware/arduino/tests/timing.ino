// Core self-test for tests/arduino: delay() and delayMicroseconds() measured with the
// DWT cycle counter, millis()/micros() samples against it, Serial formatting and echo,
// and an external interrupt counting edges on D2.
#include "cosim_scs.h"

static const unsigned long DELAYS_MS[8] = {1, 2, 7, 33, 100, 250, 1000, 70};

volatile unsigned long delay_cycles[8];
volatile unsigned long sample_ms[8], sample_us[8], sample_cycles[8];
volatile unsigned long short_us_cycles, long_us_cycles;
volatile unsigned long masked_delay_cycles, masked_after_delay;
volatile unsigned long window_start, window_end, window_pc_inside, window_pc_after;

// The alarm handler's restart of the sleep window, called on a made-up exception frame.
extern "C" void arduino_alarm_interrupt(uint32_t *frame);
extern "C" const char arduino_alarm_window[], arduino_alarm_window_end[];

static void check_alarm_window() {
  uint32_t frame[8] = {0, 0, 0, 0, 0, 0, 0, 0x01000000u};
  window_start = (unsigned long)arduino_alarm_window;
  window_end = (unsigned long)arduino_alarm_window_end;
  frame[6] = window_start + 4u;        // interrupted at the WFI, its flag load done
  arduino_alarm_interrupt(frame);
  window_pc_inside = frame[6];
  frame[6] = window_end;               // woken from the WFI: it loads the flag again anyway
  arduino_alarm_interrupt(frame);
  window_pc_after = frame[6];
}
volatile unsigned long edges;
volatile int done;
volatile int adc_a0, adc_0;
volatile unsigned long adc_cycles;

void count_edge() {
  edges++;
}

void setup() {
  DEMCR |= DEMCR_TRCENA;
  DWT_CTRL |= DWT_CTRL_CYCCNTENA;
  Serial.begin(115200);
  attachInterrupt(digitalPinToInterrupt(2), count_edge, RISING);
  for (int i = 0; i < 8; i++) {
    unsigned long c0 = DWT_CYCCNT;
    delay(DELAYS_MS[i]);
    delay_cycles[i] = DWT_CYCCNT - c0;
    sample_ms[i] = millis();
    sample_us[i] = micros();
    sample_cycles[i] = DWT_CYCCNT;
  }
  // delay() with interrupts masked: it sleeps with them served, and hands them back masked.
  noInterrupts();
  unsigned long c0 = DWT_CYCCNT;
  delay(3);
  masked_delay_cycles = DWT_CYCCNT - c0;
  unsigned long primask;
  __asm volatile ("mrs %0, primask" : "=r" (primask));
  masked_after_delay = primask;
  interrupts();
  c0 = DWT_CYCCNT;
  delayMicroseconds(10);
  short_us_cycles = DWT_CYCCNT - c0;
  c0 = DWT_CYCCNT;
  delayMicroseconds(500);
  long_us_cycles = DWT_CYCCNT - c0;

  c0 = DWT_CYCCNT;
  adc_a0 = analogRead(A0);
  adc_cycles = DWT_CYCCNT - c0;
  adc_0 = analogRead(0);
  pinMode(3, OUTPUT);
  pinMode(5, OUTPUT);
  pinMode(6, OUTPUT);
  analogWrite(3, 128);        // PWM1 ch4: phase-correct, 128/255
  analogWrite(5, 64);         // PWM0 ch1: fast PWM, 65/256
  digitalWrite(6, HIGH);      // PWM0 ch2: a level, duty 1

  check_alarm_window();
  Serial.println("timing done");
  Serial.print("int=");
  Serial.println(-42);
  Serial.print("hex=");
  Serial.println(255, HEX);
  Serial.print("float=");
  Serial.println(3.14159, 4);
  Serial.print("ms=");
  Serial.println(millis());
  done = 1;
}

void loop() {
  while (Serial.available() > 0)
    Serial.write((uint8_t)Serial.read());
  delay(2);
}
