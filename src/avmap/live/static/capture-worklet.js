// avmap live: the microphone's samples, one 128-sample render quantum at a time, to the page.
class AvmapCapture extends AudioWorkletProcessor {
  process(inputs) {
    const channel = inputs[0] && inputs[0][0];
    if (channel) this.port.postMessage(channel.slice(0));
    return true;
  }
}
registerProcessor("avmap-capture", AvmapCapture);
